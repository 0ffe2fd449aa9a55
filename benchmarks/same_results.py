"""Are two run directories the same results? `summary.json` and every `*.csv` table compared to the last written digit.

Usage::

    .venv/bin/python benchmarks/same_results.py BEFORE_DIR AFTER_DIR

For a change that must not move any number (a refactoring): run the same case at both revisions, serially (one
process is deterministic to the last bit), then compare. The summaries' wall-clock fields (`WALL_CLOCK_KEYS`) are
left out; everything else, figures' names included, must be equal, and so must every table the two runs both
wrote, row by row as text. Prints each difference; exit status 0 when there is none, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

#: Summary keys that measure the machine, not the run.
WALL_CLOCK_KEYS = frozenset({"wall_time_s", "wall_time_per_simulated_s", "timings"})


def summary_differences(before, after, path: str = "", rtol: float = 0.0) -> list[str]:
    """Where two summaries (parsed JSON) differ, as 'key.path: before != after' lines, wall-clock keys left out.
    With `rtol` > 0, numbers (not booleans) count as equal within that relative tolerance (absolute 1e-12)."""
    if isinstance(before, dict) and isinstance(after, dict):
        out = []
        for key in [k for k in before if k not in WALL_CLOCK_KEYS] + \
                   [k for k in after if k not in before and k not in WALL_CLOCK_KEYS]:
            where = f"{path}.{key}" if path else key
            if key not in after or key not in before:
                out.append(f"{where}: only in {'before' if key in before else 'after'}")
            else:
                out += summary_differences(before[key], after[key], where, rtol)
        return out
    if isinstance(before, list) and isinstance(after, list) and len(before) == len(after):
        return [line for k, (b, a) in enumerate(zip(before, after))
                for line in summary_differences(b, a, f"{path}[{k}]", rtol)]
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (before, after))
    if rtol > 0.0 and numbers:
        return [] if math.isclose(before, after, rel_tol=rtol, abs_tol=1e-12) else [f"{path}: {before!r} != {after!r}"]
    return [] if before == after and type(before) is type(after) else [f"{path}: {before!r} != {after!r}"]


def table_differences(before: Path, after: Path, shown: int = 3) -> list[str]:
    """Rows of two CSV files that differ as text (the first `shown` of them), and a row-count mismatch."""
    rows_before, rows_after = before.read_text().splitlines(), after.read_text().splitlines()
    out = []
    if len(rows_before) != len(rows_after):
        out.append(f"{before.name}: {len(rows_before)} rows before, {len(rows_after)} after")
    changed = [k for k, (b, a) in enumerate(zip(rows_before, rows_after)) if b != a]
    for k in changed[:shown]:
        out.append(f"{before.name} line {k + 1}:\n  before {rows_before[k]}\n  after  {rows_after[k]}")
    if len(changed) > shown:
        out.append(f"{before.name}: {len(changed) - shown} more lines differ")
    return out


def differences(before: Path, after: Path) -> list[str]:
    """Every difference between two run directories' summaries and shared tables."""
    summaries = [Path(d) / "summary.json" for d in (before, after)]
    missing = [str(p) for p in summaries if not p.is_file()]
    if missing:
        return [f"no summary: {', '.join(missing)}"]
    out = summary_differences(*(json.loads(p.read_text()) for p in summaries))
    tables_before = {p.name for p in Path(before).glob("*.csv")}
    tables_after = {p.name for p in Path(after).glob("*.csv")}
    out += [f"{name}: only in {'before' if name in tables_before else 'after'}"
            for name in sorted(tables_before ^ tables_after)]
    for name in sorted(tables_before & tables_after):
        out += table_differences(Path(before) / name, Path(after) / name)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    found = differences(args.before, args.after)
    for line in found:
        print(line)
    tables = sorted(p.name for p in args.before.glob("*.csv"))
    print(f"{args.before} vs {args.after}: " + (f"{len(found)} differences" if found else
                                               f"identical (summary.json, {', '.join(tables)})"))
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
