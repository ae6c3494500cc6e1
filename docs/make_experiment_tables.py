"""Rewrite the study tables of docs/experiments.md from two results.json files.

Usage (from the repository root, after the two studies of one commit)::

    python -m experiments.button_press --out results/button_press --jobs 2
    python -m experiments.box_push --out results/box_push --jobs 2
    python docs/make_experiment_tables.py results/button_press/results.json \
        results/box_push/results.json --commit "$(git rev-parse --short HEAD)"

Each table block of docs/experiments.md sits between ``<!-- BEGIN TABLES <task>-<part> -->``
and ``<!-- END TABLES <task>-<part> -->`` (part ``paper``: the paper's conditions; ``tracking``:
the tracking rows and the rows they are compared with); the block is replaced by the run line
and the rows of :func:`experiments.report.markdown_summary` of that task's results.json. Run
``--check`` to fail (exit 1) instead of writing when the document differs.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from anywhere: this checkout's experiments
    sys.path.insert(0, str(ROOT))
DOC = ROOT / "docs" / "experiments.md"
TRACKING = ("3", "4", "3-lqt", "4-lqt", "2a-hold", "2b-hold", "3-hold", "3-lqt-hold")
COMMANDS = {
    "button": "python -m experiments.button_press --out results/button_press --jobs 2",
    "box": "python -m experiments.box_push --out results/box_push --jobs 2",
}


def _split(md: str) -> tuple[list[str], list[str], list[str], list[str]]:
    """(condition header, condition rows, paired header, paired rows) of markdown_summary."""
    blocks = [b.strip().splitlines() for b in md.strip().split("\n\n") if b.strip()]
    cond = next(b for b in blocks if b[0].startswith("| condition"))
    paired = next((b for b in blocks if b[0].startswith("| paired test")), None)
    if paired is None:
        paired = ["| paired test |", "|---|"]
    return cond[:2], cond[2:], paired[:2], paired[2:]


def _name(row: str) -> str:
    return row.split("|")[1].strip()


def tables(results: dict, part: str) -> str:
    """The markdown of one block's tables (``part``: "paper" or "tracking")."""
    from experiments.report import markdown_summary

    ch, rows, ph, pairs = _split(markdown_summary(results))
    if part == "paper":
        rows = [r for r in rows if "lqt" not in _name(r)]
        pairs = [p for p in pairs if "lqt" not in _name(p)]
    else:
        rows = sorted(
            (r for r in rows if _name(r) in TRACKING), key=lambda r: TRACKING.index(_name(r))
        )
        pairs = [p for p in pairs if "lqt" in _name(p)]
    out = "\n".join(ch + rows)
    if pairs:
        out += "\n\n" + "\n".join(ph + pairs)
    return out


def block(task: str, part: str, results: dict, commit: str, machine: str) -> str:
    what = (
        "the rows of the paper's conditions"
        if part == "paper"
        else "the tracking rows and the rows they are compared with"
    )
    return (
        f"Command: `{COMMANDS[task]}` (any `--jobs` gives the same results.json); the tables "
        f"are `experiments.report.markdown_summary` of its `results.json`, {what}, written by "
        f"`docs/make_experiment_tables.py`. Run: commit {commit}, {machine}.\n\n"
        + tables(results, part)
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("button", type=Path, help="the button study's results.json")
    ap.add_argument("box", type=Path, help="the box study's results.json")
    ap.add_argument("--commit", help="the commit the studies ran at (default: HEAD)")
    ap.add_argument("--machine", default=None, help="where they ran (default: CPU and count)")
    ap.add_argument("--doc", type=Path, default=DOC)
    ap.add_argument("--check", action="store_true", help="exit 1 if the document would change")
    a = ap.parse_args(argv)
    commit = a.commit or subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()
    machine = a.machine or f"{platform.processor() or platform.machine()}"
    res = {}
    for task, path in (("button", a.button), ("box", a.box)):
        try:
            res[task] = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            print(f"{path}: cannot read the {task} study's results.json ({exc})", file=sys.stderr)
            return 2
        if res[task].get("task") != task:
            print(f"{path}: is the {res[task].get('task')!r} study, not {task!r}", file=sys.stderr)
            return 2
    text = a.doc.read_text()
    new = text
    for task in ("button", "box"):
        for part in ("paper", "tracking"):
            tag = f"{task}-{part}"
            pat = re.compile(
                rf"(<!-- BEGIN TABLES {tag} -->\n)(.*?)(\n<!-- END TABLES {tag} -->)", re.S
            )
            if not pat.search(new):
                print(f"{a.doc}: no BEGIN/END TABLES {tag} markers", file=sys.stderr)
                return 2
            body = block(task, part, res[task], commit, machine)
            new = pat.sub(lambda m, body=body: m.group(1) + body + m.group(3), new)
    if a.check:
        return 0 if new == text else 1
    a.doc.write_text(new)
    print(f"wrote {a.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
