"""Collects the measured max errors of the parity suite into one Markdown table,
written to target/parity_table.md and printed at the end of the run.

Each row travels as a user property of its test's report, so the table is whole when pytest-xdist runs the
tests in worker processes: the reports, not the workers' memory, reach the process that prints."""

from __future__ import annotations

from pathlib import Path

import pytest

ROWS: list[tuple[str, str, str, str, float, float]] = []
TABLE = Path(__file__).resolve().parent.parent / "target" / "parity_table.md"
PROPERTY = "parity row"


@pytest.fixture
def record(request):
    def add(section: str, item: str, dtype: str, quantity: str, error: float, tolerance: float) -> None:
        request.node.user_properties.append((PROPERTY, (section, item, dtype, quantity, float(error), float(tolerance))))
    return add


def pytest_runtest_logreport(report):
    if report.when == "call":
        ROWS.extend(tuple(row) for name, row in report.user_properties if name == PROPERTY)


def pytest_terminal_summary(terminalreporter):
    if not ROWS:
        return
    lines = ["| section | item | dtype | quantity | max error | tolerance |", "|---|---|---|---|---|---|"]
    for section, item, dtype, quantity, error, tol in sorted(ROWS):
        lines.append(f"| {section} | {item} | {dtype} | {quantity} | {error:.3g} | {tol:.3g} |")
    text = "\n".join(lines) + "\n"
    TABLE.parent.mkdir(exist_ok=True)
    TABLE.write_text(text)
    terminalreporter.write_sep("=", f"parity: measured max errors (also in {TABLE.relative_to(TABLE.parent.parent)})")
    terminalreporter.write(text)
