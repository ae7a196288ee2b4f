"""Condenses target/parity_table.md (one row per case) into the README's tables:
`python -m parity_tests.summary`. Each cell is the worst case over shapes (ops),
random and trained weights (models) or frames (kinematics)."""

from __future__ import annotations

from collections import defaultdict

from .conftest import TABLE


def read_rows() -> list[tuple[str, str, str, str, float, float]]:
    rows = []
    for line in TABLE.read_text().splitlines()[2:]:
        section, item, dtype, quantity, error, tol = (c.strip() for c in line.strip("|").split("|"))
        rows.append((section, item, dtype, quantity, float(error), float(tol)))
    return rows


def worst(cells: list[tuple[float, float]]) -> str:
    """Max error, and the largest share of its tolerance any case used."""
    error = max(e for e, _ in cells)
    share = max((e / t for e, t in cells if t > 0), default=0.0)
    return f"{error:.2g} ({share:.0%})"


def cell(quantity: str, cells: list[tuple[float, float]]) -> str:
    if "fraction" in quantity:  # a floor to reach, not an error bound
        return f"{min(e for e, _ in cells):.4g} (floor {max(t for _, t in cells):.4g})"
    return worst(cells)


def table(header: list[str], rows: dict, columns: list[str]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for key, cells in rows.items():
        lines.append("| " + " | ".join(list(key) + [cell(c, cells[c]) if c in cells else "-" for c in columns]) + " |")
    return "\n".join(lines)


def main() -> None:
    rows = read_rows()
    ops, models, rollouts, kin = (defaultdict(lambda: defaultdict(list)) for _ in range(4))
    for section, item, dtype, quantity, error, tol in rows:
        if section == "op":
            ops[(item,)][dtype].append((error, tol))
        elif section == "model step":
            models[(item.split(" ")[0], dtype)][quantity].append((error, tol))
        elif section == "rollout 400":
            rollouts[(item, dtype)][quantity].append((error, tol))
        elif section == "kinematics":
            kin[(item.split(" ")[0],)][f"{quantity} {dtype}"].append((error, tol))
    quantities = sorted({q for cells in models.values() for q in cells})
    roll_q = sorted({q for cells in rollouts.values() for q in cells})
    kin_q = ["Rust position (m) float64", "Rust rotation (rad) float64",
             "pytorch-kinematics position (m) float64", "pytorch-kinematics position (m) float32"]
    print("Max abs error (share of the tolerance used). Ops, worst over shapes:\n")
    print(table(["op", "f32", "f64"], dict(sorted(ops.items())), ["f32", "f64"]))
    print("\nOne model step, worst over random and trained weights:\n")
    print(table(["model", "dtype", *quantities], dict(sorted(models.items())), quantities))
    print("\n400-step closed-loop rollouts (each side feeds back its own predictions):\n")
    print(table(["model", "dtype", *roll_q], dict(sorted(rollouts.items())), roll_q))
    print("\nForward kinematics against Pinocchio, 1000 configurations, worst over frames:\n")
    print(table(["robot", *kin_q], dict(sorted(kin.items())), kin_q))


if __name__ == "__main__":
    main()
