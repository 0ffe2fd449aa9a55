"""Does the error bar of `dolfinx-pfem run CASE --error-bar` cover the answer of a finer mesh?

For each case below: the case with `--error-bar` (its mesh and two coarser ones, ratio √2), then the same case
on a mesh √2 finer than its own. A headline's bar covers when |f_finer − f_fine| ≤ U, U the bar of the fine
run. The check is reported headline by headline and case by case (a case covers when all its headlines with a
bar do), whether it passes or not. Each run is a process of its own with one BLAS thread; costs are the runs'
wall times on this machine.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/error_bar_coverage.py \\
        --out benchmarks/results/error_bar_coverage.json           # about 25 min
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
QUIET = ["output.fields=false"]
#: (label, built-in case, overrides): the scenes at a cost that lets the finer run finish in minutes.
CASES = [
    ("column a=1, Drucker-Prager", "column", []),
    ("column a=1, mu(I)", "column-mu-i", []),
    ("quick silo, Drucker-Prager", "silo-quick", []),
    ("quick silo, mu(I)", "silo-quick-mu-i", []),
    ("mill 35 %, 6 mm cells, 1 revolution", "mill", ["mesh.size=0.006", "mesh.fine_size=0.006",
                                                     "mill.revolutions=1.0"]),
]


def _run(arguments: list[str]) -> tuple[int, float, str]:
    command = [sys.executable, "-m", "dolfinx_pfem", "run", *arguments]
    start = time.perf_counter()
    proc = subprocess.run(command, capture_output=True, text=True,
                          env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    return proc.returncode, time.perf_counter() - start, (proc.stderr.strip().splitlines() or [""])[-1]


def _sets(items: list[str]) -> list[str]:
    return [part for item in items for part in ("--set", item)]


def check_case(label: str, case: str, overrides: list[str], scratch: Path) -> dict:
    """The triplet with its bars, the finer run and the coverage of each headline."""
    from dolfinx_pfem import api

    resolved = api.load_case(case, overrides)
    triplet, finer = scratch / "triplet", scratch / "finer"
    status, wall, message = _run([case, "--out", str(triplet), "--error-bar", *_sets(overrides + QUIET)])
    row = {"label": label, "case": case, "overrides": overrides, "mesh_size": resolved.mesh.size,
           "fine_size": resolved.mesh.fine_size, "triplet_wall_s": wall}
    if status != 0:
        return {**row, "failed": f"triplet: {message}"}
    bars = json.loads((triplet / "summary.json").read_text(encoding="utf-8"))["error_bar"]["headlines"]
    ratio = math.sqrt(2.0)
    refine = [f"mesh.size={resolved.mesh.size / ratio!r}", f"mesh.fine_size={resolved.mesh.fine_size / ratio!r}"]
    status, wall, message = _run([case, "--out", str(finer), *_sets(overrides + QUIET + refine)])
    row["finer_wall_s"] = wall
    if status != 0:
        return {**row, "bars": bars, "failed": f"finer run: {message}"}
    finer_summary = json.loads((finer / "summary.json").read_text(encoding="utf-8"))
    from dolfinx_pfem.error_bar import HEADLINES

    headlines = {}
    for headline in HEADLINES[resolved.scene]:
        bar = bars[headline.name]
        value = headline.read(finer_summary)
        entry = {"fine": bar["value"], "error_bar": bar["error_bar"], "relative": bar.get("relative"),
                 "convergence": bar.get("convergence"), "observed_order": bar.get("observed_order"),
                 "grid_error_bar": bar.get("grid_error_bar"), "standard_error": bar.get("standard_error"),
                 "values": bar["values"], "finer": value}
        if bar["error_bar"] is not None and value is not None:
            entry["miss"] = abs(value - bar["value"])
            entry["covered"] = entry["miss"] <= bar["error_bar"]
        headlines[headline.name] = entry
    checked = [h["covered"] for h in headlines.values() if "covered" in h]
    return {**row, "headlines": headlines, "covered": bool(checked) and all(checked)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "error_bar_coverage.json")
    parser.add_argument("--only", default=None, help="comma-separated case labels' prefixes to run")
    args = parser.parse_args()
    rows = []
    for label, case, overrides in CASES:
        if args.only and not any(label.startswith(prefix) for prefix in args.only.split(",")):
            continue
        with tempfile.TemporaryDirectory() as scratch:
            row = check_case(label, case, overrides, Path(scratch))
        rows.append(row)
        print(json.dumps(row), flush=True)
    covered = sum(1 for row in rows if row.get("covered"))
    record = {"refinement_ratio": math.sqrt(2.0), "cases": rows, "cases_covered": covered, "cases_run": len(rows)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    print(f"covered: {covered} of {len(rows)} cases")
    return 0


if __name__ == "__main__":
    sys.exit(main())
