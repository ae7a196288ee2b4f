"""Writes that survive a kill or a power cut: a file or a whole directory is replaced in one step, after its
contents are on disk, so a reader finds the old version or the complete new one, never a mix."""

from __future__ import annotations

import ctypes
import os
import shutil
from pathlib import Path
from typing import Callable

_RENAME_EXCHANGE = 2  # renameat2 flag (Linux 3.15): swap two paths atomically, directories included
_AT_FDCWD = -100


def fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomically(path: str | os.PathLike, write: Callable[[Path], None]) -> None:
    """`write(tmp)` fills a temporary file beside `path`; it is fsynced, renamed over `path`, and the directory
    fsynced, so `path` is always either the old file or the whole new one."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    fsync_path(tmp)
    os.replace(tmp, path)
    fsync_path(path.parent)


def _exchange(a: Path, b: Path) -> bool:
    """Swaps two paths in one step where the kernel can (Linux renameat2); False where it cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    return renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0


def replace_directory(root: str | os.PathLike, fill: Callable[[Path], None]) -> None:
    """`fill(tmp)` writes a new version of directory `root` into a fresh directory beside it; its files are fsynced
    and it takes `root`'s place in one rename (an atomic exchange if `root` exists), then the old one is removed.
    Leftovers of a run killed before its exchange are removed first."""
    root = Path(root)
    parent = root.parent
    parent.mkdir(parents=True, exist_ok=True)
    for stale in parent.glob(f".{root.name}.new-*"):
        shutil.rmtree(stale, ignore_errors=True)
    tmp = parent / f".{root.name}.new-{os.getpid()}"
    tmp.mkdir()
    fill(tmp)
    for item in tmp.iterdir():
        if item.is_file():
            fsync_path(item)
    fsync_path(tmp)
    if not root.exists():
        os.rename(tmp, root)
    elif _exchange(tmp, root):
        shutil.rmtree(tmp)  # now the old version
    else:  # no atomic exchange here: a kill between these two renames leaves the old version beside root
        old = parent / f".{root.name}.old-{os.getpid()}"
        os.rename(root, old)
        os.rename(tmp, root)
        shutil.rmtree(old)
    fsync_path(parent)
