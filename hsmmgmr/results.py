"""Reading the studies' results.json files (``hsmmgmr compare``)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

__all__ = ["load_results", "compare_table"]

_COMPARE_COLS = (
    ("success_rate", "success", ".2f"),
    ("scc", "SCC", ".4f"),
    ("rmse_position_m", "RMSE pos [m]", ".4f"),
    ("rmse_stiffness_nm_per_rad", "RMSE k [Nm/rad]", ".3f"),
    ("rmse_force_n", "RMSE F [N]", ".3f"),
    ("peak_force_n", "peak F [N]", ".2f"),
)


def load_results(path: str | Path) -> dict:
    """A study's results.json; ValueError naming the file if it is not one."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such file")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(data, dict) or not isinstance(data.get("conditions"), dict):
        raise ValueError(f"{p}: not a results.json of hsmmgmr (no 'conditions' object)")
    return data


def compare_table(paths: Sequence[str | Path]) -> str:
    """The table of ``hsmmgmr compare``: one row per run and condition, trials included, and
    the conditions' descriptions (where results.json has them) as a legend below."""
    runs = [(p, load_results(p)) for p in paths]
    lines = []
    head = f"{'run':<28} {'task':<7} {'cond':>7} {'trials':>6} " + " ".join(
        f"{h:>15}" for _, h, _ in _COMPARE_COLS
    )
    lines.append(head)
    legend: dict[str, str] = {}
    for path, data in runs:
        name = Path(path).parent.name or Path(path).name
        for cond, c in data["conditions"].items():
            if not isinstance(c, dict):
                raise ValueError(f"{path}: condition {cond!r} is not an object")
            cells = []
            for key, _, spec in _COMPARE_COLS:
                v = c.get(key)
                cells.append(f"{'-' if v is None else format(float(v), spec):>15}")
            n = c.get("trials")
            lines.append(
                f"{name[:28]:<28} {str(data.get('task', '?')):<7} {cond:>7} "
                f"{'-' if n is None else int(n):>6} " + " ".join(cells)
            )
            if c.get("description"):
                legend.setdefault(str(cond), str(c["description"]))
    for cond, text in legend.items():
        lines.append(f"  {cond}: {text}")
    return "\n".join(lines)
