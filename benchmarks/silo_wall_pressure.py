"""Wall pressures of a static slender silo at rest against Janssen and EN 1991-4, by the way it is filled.

The silo of issue 24's acceptance: D 1.2 m, fill 4 m, wall friction 0.4, outlet 0.2 m (closed), 60 mm cells;
the paper's pellets (ρ 2300 kg/m³, κ 60 MPa, b1 = 1) with their shear modulus G = 7 MPa (Poisson ratio 0.44:
an elastic fill's lateral ratio ν/(1 − ν) = 0.80) and with G = 23 MPa (ν = 0.33, ν/(1 − ν) = 0.50). Each is
filled by the gravity ramp over 0.25 s and over 1.2 s, and in 10 and 20 layers over 1.2 s, then settles 0.4 s.
Per run: the K of the Janssen law that fits the wall pressure at the opening best, its RMS deviation over
5–95 % of the height and the largest pressure, both relative to Janssen's saturation ρ g D/(4 μ), from
`summary.json`'s `wall_pressure_design`.

    .venv/bin/python benchmarks/silo_wall_pressure.py --out benchmarks/results/silo_wall_pressure.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SILO = ["silo.diameter=1.2", "silo.fill_height=4.0", "silo.wall_friction=0.4", "silo.outlet_diameter=0.2",
        "mesh.size=0.06", "mesh.fine_size=0.04", "output.every=0.05", "output.fields=false", "output.figures=false"]
#: 4 m of fill, π 0.36 m² section: 4.524 m³ in 1.2 s.
FILL_RATE = 3.7699
FILLINGS = {
    "ramp 0.25 s": ["silo.fill_time=0.25", "silo.outlet_open_time=0.65", "time.end=0.65"],
    "ramp 1.2 s": ["silo.fill_time=1.2", "silo.outlet_open_time=1.6", "time.end=1.6"],
    "10 layers": ['silo.filling="layers"', "silo.fill_layers=10", f"silo.fill_rate={FILL_RATE}",
                  "silo.outlet_open_time=0.4", "time.end=1.6001"],
    "20 layers": ['silo.filling="layers"', "silo.fill_layers=20", f"silo.fill_rate={FILL_RATE}",
                  "silo.outlet_open_time=0.4", "time.end=1.6001"],
}
SHEAR_MODULI = {"G 7 MPa (nu 0.44)": 7e6, "G 23 MPa (nu 0.33)": 23e6}
KEYS = ("fitted_lateral_ratio", "rms_dev_rel_fitted", "rms_dev_rel_en", "en_lateral_ratio", "max_over_saturation")


def run_one(settings: list[str], workdir: Path) -> dict:
    """One run of the CLI; its confinement's scalars and design comparison, wall and CPU time."""
    command = [sys.executable, "-m", "dolfinx_pfem", "run", "silo-quick", "--out", str(workdir)]
    for item in settings:
        command += ["--set", item]
    start = time.perf_counter()
    proc = subprocess.run(command, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        return {"failed": (proc.stderr.strip().splitlines() or ["?"])[-1], "wall_time_s": wall}
    summary = json.loads((workdir / "summary.json").read_text(encoding="utf-8"))
    design = summary.get("wall_pressure_design") or {}
    confinement = summary.get("confinement") or {}
    return {**{key: design.get(key) for key in KEYS},
            "measured_lateral_ratio": confinement.get("lateral_pressure_ratio"),
            "wall_force_over_weight": confinement.get("wall_force_over_weight"),
            "wall_time_s": wall, "steps": summary.get("steps")}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "silo_wall_pressure.json")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for material, shear in SHEAR_MODULI.items():
            for filling, settings in FILLINGS.items():
                workdir = Path(scratch) / f"{len(rows)}"
                row = {"material": material, "filling": filling,
                       **run_one(SILO + settings + [f"material.shear_modulus={shear!r}"], workdir)}
                rows.append(row)
                print(json.dumps(row), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"silo": SILO, "fill_rate_m3_s": FILL_RATE, "rows": rows}, indent=2) + "\n",
                        encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
