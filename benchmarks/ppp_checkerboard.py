"""Pressure checkerboard in flowing cells under four forms of the PPP stabilisation.

Variants of the mass balance's stabilisation term S(·, q) (forms/ppp.py, forms/mixed_up.py):

  a  S(p − p_n) with 1/G            (the form in the code)
  b  S(p − p_n) with 1/(max(β, β_min) G) per cell (β the Impl-Ex deviator factor, a flowing cell's effective
     shear modulus is βG)
  c  S(p) with 1/G
  d  S(p) with 1/(max(β, β_min) G)
  b@0.1 etc.: variant b with another floor β_min (default 1e-3)

The variants are installed in the child process by monkeypatching `mixed_up.pressure_projection` (by
linearity S(p − p_n) + S(p_n) = S(p)) and, for b/d, a DG0 compliance Function per step that is set from
`implex_factor` before every assembly (a DG0 coefficient, not a division: with a division in the integrand
UFL 2022.2 merges the two quadrature rules and S vanishes, see forms/ppp.py).

Scenes (serial, no fields or figures):
  silo  `silo-quick` stopped 1.5 s after the gate opens (time.end = 2.0); index sampled every 10 steps from
        0.5 s after the opening, region: cells whose centroid lies within 2 outlet diameters of the outlet
        centre (r, z) = (0, 0), z ≥ 0. Flow rate: the summary's volume_flow_rate_m3_s.
  mill  `mill` with small settings (mesh 6 mm, ramp 0.3 s, 0.3 revolution, max_dt 1 ms); index sampled every
        10 steps after the ramp, region (the cascade): cells whose mean nodal speed exceeds the rim speed ωR.
        Torque: the summary's mean_torque_nm.
A second region in both scenes: all cells with Impl-Ex β < 0.5 ("yielding", on the yield surface); the
samples also keep the median β in the first region and the index of the region's least-squares plane (the
floor the irregular mesh alone gives a smooth field).
The index (dolfinx_pfem/checkerboard.py) is the RMS of the nodal pressure about its patch-smoothed field over
the RMS of the smoothed field, dimensionless; the json keeps the mean of the samples and the absolute jump, Pa.
The scatter of the results is estimated from perturbed baselines (variant a with time.dt and mesh size × 1.05,
`a~`, and × 0.95, `a~2`), because a serial run repeats bit for bit.

    .venv/bin/python benchmarks/ppp_checkerboard.py --workdir /tmp/ppp_cb \
        --variants a,b,c,d,a~,a~2,b@0.01,b@0.03,b@0.1,b@0.3     # 20 runs of 30-60 s + 8 test runs, ~17 min
    .venv/bin/python benchmarks/ppp_checkerboard.py --reuse --workdir /tmp/ppp_cb --variants ...   # re-read, re-chart

Every variant except the perturbed copies also runs TESTS (the rest state, hydrostatic and elastic columns,
cantilever) with the variant installed (this file doubles as the pytest plugin); the json keeps the failures.

Writes benchmarks/results/ppp_checkerboard.json and ppp_checkerboard.png.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
VARIANTS = {"a": (False, False), "b": (False, True), "c": (True, False), "d": (True, True)}  # (full p, 1/(βG))
BETA_FLOOR = 1e-3
YIELDING_BETA = 0.5      # cells with β below this are "on the yield surface" (the second region of every scene)
SAMPLE_EVERY = 10
SCENES = {
    "silo": ["silo-quick", "time.end=2.0", "output.fields=false", "output.figures=false",
             "output.checkpoint_minutes=0"],
    "mill": ["mill", "mesh.size=0.006", "mesh.fine_size=0.006", "mill.ramp_time=0.3", "mill.revolutions=0.3",
             "output.every=0.01", "time.max_dt=1e-3", "mill.step_angle=1.0", "output.fields=false",
             "output.figures=false"],
}
PERTURBED = {"silo": [["time.dt=1.05e-3", "mesh.size=0.105", "mesh.fine_size=0.042"],
                      ["time.dt=0.95e-3", "mesh.size=0.095", "mesh.fine_size=0.038"]],
             "mill": [["time.dt=1.05e-4", "mesh.size=0.0063", "mesh.fine_size=0.0063"],
                      ["time.dt=0.95e-4", "mesh.size=0.0057", "mesh.fine_size=0.0057"]]}


# ------------------------------------------------------------------------------------------------ child
def install_variant(variant: str, compliances: dict) -> None:
    """Patch the PPP term of every step built from now on to `variant` (see the module docstring)."""
    import numpy as np
    from dolfinx import fem

    from dolfinx_pfem import solver
    from dolfinx_pfem.forms import mixed_up

    letter, _, floor_text = variant.partition("@")      # "b@0.1": variant b with β_min = 0.1
    full, flowing = VARIANTS[letter]
    floor = float(floor_text) if floor_text else BETA_FLOOR
    residual, projection, assemble = mixed_up.step_residual, mixed_up.pressure_projection, \
        solver.MixedStep._assemble_residual
    current = {}

    def patched_projection(increment, q, compliance, msh, weight=1.0):
        c = current["c"]
        p = increment + c.pressure_old if full else increment
        return projection(p, q, current["compliance"] if flowing else compliance, msh, weight=weight)

    def patched_residual(kin, msh, trial, test, c, deviatoric, stabilised=True):
        current["c"] = c
        if flowing:
            current["compliance"] = compliances[id(c)] = fem.Function(c.implex_factor.function_space)
        return residual(kin, msh, trial, test, c, deviatoric, stabilised)

    def patched_assemble(self):
        f = compliances.get(id(self.coefficients))
        if f is not None:   # 1/(βG), set after solve() has set β for this step
            f.x.array[:] = 1.0 / (self.material.shear_modulus * np.maximum(self.implex_factor.x.array, floor))
        return assemble(self)

    mixed_up.pressure_projection = patched_projection
    mixed_up.step_residual = patched_residual
    solver.MixedStep._assemble_residual = patched_assemble


def region_of(scene: str, case, points, triangles, velocity):
    """Boolean cell mask of the measured region (see the module docstring)."""
    import numpy as np

    centroids = points[triangles].mean(axis=1)
    if scene == "silo":
        d = case.silo.outlet_diameter
        return (np.hypot(centroids[:, 0], centroids[:, 1]) <= 2.0 * d) & (centroids[:, 1] >= 0.0)
    from dolfinx_pfem.scenes.mill.driver import schedule
    rim = schedule(case)["omega_rad_s"] * 0.5 * case.mill.diameter
    return np.linalg.norm(velocity[triangles].mean(axis=1), axis=1) > rim


def linear_fit(points, triangles, pressure, mask):
    """The least-squares plane through the region's nodal pressures, evaluated at every node, Pa: its index is
    the floor that the mesh's irregularity alone gives a smooth field (0 on a structured mesh)."""
    import numpy as np

    nodes = np.unique(triangles[mask])
    if len(nodes) < 3:
        return pressure.copy()
    design = np.column_stack([np.ones(len(points)), points[:, 0], points[:, 1]])
    coefficients = np.linalg.lstsq(design[nodes], pressure[nodes], rcond=None)[0]
    return design @ coefficients


def child(scene: str, variant: str, out: Path, extra: list[str]) -> int:
    """Run one scene with one variant in this process; write the index samples beside summary.json."""
    import numpy as np

    from dolfinx_pfem import checkerboard, cli, pfem
    from dolfinx_pfem.config import load_case

    overrides = SCENES[scene][1:] + extra
    case = load_case(SCENES[scene][0], overrides)
    start = case.silo.outlet_open_time + 0.5 if scene == "silo" else case.mill.ramp_time
    compliances, samples, counter = {}, [], [0]
    install_variant(variant, compliances)
    taken = pfem.PfemDomain.step_taken

    def sampling_step_taken(self):
        taken(self)
        counter[0] += 1
        if self.step.time >= start and counter[0] % SAMPLE_EVERY == 0:
            points, triangles, pressure, velocity = checkerboard.step_arrays(self.step)
            mask = region_of(scene, case, points, triangles, velocity)
            result = checkerboard.checkerboard_index(points, triangles, pressure, mask)
            floor = checkerboard.checkerboard_index(points, triangles, linear_fit(points, triangles, pressure, mask),
                                                    mask)
            beta = self.step.implex_factor.x.array[:len(triangles)]
            yielding = checkerboard.checkerboard_index(points, triangles, pressure, beta < YIELDING_BETA)
            samples.append({"time_s": self.step.time, **result.as_dict(), "linear_floor": floor.index,
                            "beta_median": float(np.median(beta[mask])) if mask.any() else float("nan"),
                            "yielding_index": yielding.index, "yielding_cells": int(np.sum(beta < YIELDING_BETA))})

    pfem.PfemDomain.step_taken = sampling_step_taken
    argv = ["run", SCENES[scene][0], "--out", str(out)]
    for item in overrides:
        argv += ["--set", item]
    status = cli.main(argv)
    (out / "checkerboard_samples.json").write_text(json.dumps(samples, indent=1) + "\n")
    return status


# ------------------------------------------------------------------------------------------------ tests
TESTS = ["tests/test_solver.py", "tests/test_stabilisation.py"]   # rest state, hydrostatic/elastic columns, cantilever


def pytest_configure(config):
    """As a pytest plugin (`-p ppp_checkerboard`, benchmarks/ on PYTHONPATH): install $PPP_VARIANT first."""
    variant = os.environ.get("PPP_VARIANT", "a")
    if variant != "a":
        install_variant(variant, {})


def run_tests(variant: str, workdir: Path, reuse: bool) -> dict:
    """Run TESTS serially under `variant`; returns the pass/fail counts and the failed test ids."""
    log = workdir / f"tests_{variant}.log"
    if not (reuse and log.exists()):
        env = dict(os.environ, PPP_VARIANT=variant, PYTHONPATH=str(Path(__file__).resolve().parent),
                   OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        with open(log, "w") as out:
            subprocess.run([sys.executable, "-m", "pytest", "-p", "no:xdist", "-p", "no:cacheprovider", "-p",
                            "ppp_checkerboard", "-q", "-rf", *TESTS], cwd=Path(__file__).resolve().parent.parent,
                           env=env, stdout=out, stderr=subprocess.STDOUT, check=False)
    text = log.read_text()
    failed = sorted({line.split()[1] for line in text.splitlines() if line.startswith("FAILED ")})
    last = [line for line in text.splitlines() if " passed" in line or " failed" in line]
    return {"variant": variant, "failed": failed, "outcome": last[-1].strip("= ") if last else "no result"}


# ------------------------------------------------------------------------------------------------ parent
def run_child(scene: str, variant: str, workdir: Path, reuse: bool) -> dict:
    base, tilde, copy = variant.partition("~")      # "X~" / "X~2": variant X on the first / second perturbed setup
    out = workdir / (f"{scene}_{base}_perturbed{copy}" if tilde else f"{scene}_{base}")
    extra = PERTURBED[scene][int(copy or 1) - 1] if tilde else []
    if not (reuse and (out / "summary.json").exists()):
        out.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        t0 = time.perf_counter()
        with open(out / "run.log", "w") as log:
            subprocess.run([sys.executable, __file__, "--child", scene, base, str(out), *extra],
                           env=env, stdout=log, stderr=subprocess.STDOUT, check=False)
        (out / "elapsed_s").write_text(f"{time.perf_counter() - t0}\n")
    return collect(scene, variant, out)


def collect(scene: str, variant: str, out: Path) -> dict:
    row = {"scene": scene, "variant": variant, "dir": str(out)}
    if not (out / "summary.json").exists():
        row["failed"] = (out / "run.log").read_text()[-2000:] if (out / "run.log").exists() else "no log"
        return row
    summary = json.loads((out / "summary.json").read_text())
    samples = json.loads((out / "checkerboard_samples.json").read_text())
    finite = [s for s in samples if math.isfinite(s["index"])]
    mean = (lambda key: sum(s[key] for s in finite) / len(finite)) if finite else (lambda key: float("nan"))
    median = (lambda key: sorted(s[key] for s in finite)[len(finite) // 2]) if finite else (lambda key: math.nan)
    row.update({"index_mean": mean("index"), "index_median": median("index"),
                "index_of_means": mean("jump_rms_pa") / mean("smooth_rms_pa") if finite else math.nan,
                "linear_floor_mean": mean("linear_floor"), "yielding_index_median": median("yielding_index"),
                "yielding_index_mean": mean("yielding_index"), "yielding_cells_mean": mean("yielding_cells"),
                "beta_median_in_region_mean": mean("beta_median"), "jump_rms_pa_mean": mean("jump_rms_pa"),
                "smooth_rms_pa_mean": mean("smooth_rms_pa"), "samples": len(finite),
                "region_nodes_mean": mean("nodes"), "steps": summary["steps"], "nodes": summary["nodes"],
                "wall_time_s": summary["wall_time_s"], "volume_change_rel": summary.get("volume_change_rel")})
    if scene == "silo":
        row["flow_rate_m3_s"] = summary["volume_flow_rate_m3_s"]
    else:
        row["torque_nm"] = summary["mean_torque_nm"]
        row["torque_std_nm"] = summary.get("torque_std_nm")
    return row


def chart(rows: list[dict], path: Path, failing: set[str] = frozenset()) -> None:
    """Bars per variant: the two scenes' indices (median of the samples) and their scalar results; the
    baseline's perturbed copies (a~, a~2) in grey show the run-to-run scatter; hatched: the variant fails TESTS."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("silo", "index_median", "silo outlet region: index (median)"),
              ("mill", "index_median", "mill cascade (v > ωR): index (median)"),
              ("mill", "yielding_index_median", "mill, cells with β < 0.5: index (median)"),
              ("silo", "flow_rate_m3_s", "silo flow rate, m³/s"), ("mill", "torque_nm", "mill torque, N·m")]
    fig, axes = plt.subplots(1, len(panels), figsize=(18, 3.8))
    for ax, (scene, key, title) in zip(axes, panels):
        sel = [r for r in rows if r["scene"] == scene and key in r]
        colours = ["0.6" if r["variant"].startswith("a") else "tab:blue" for r in sel]
        bars = ax.bar([r["variant"] for r in sel], [r[key] for r in sel], color=colours)
        for bar, r in zip(bars, sel):
            if r["variant"] in failing:
                bar.set_hatch("///")
                bar.set_edgecolor("white")
        if key == "torque_nm" and sel:
            ax.set_ylim(0.95 * min(r[key] for r in sel), 1.02 * max(r[key] for r in sel))
        ax.set_title(title, fontsize=9)
        ax.tick_params(axis="x", labelrotation=60, labelsize=8)
    fig.suptitle("PPP variants: a S(p−pₙ)/G (current; a~, a~2 perturbed copies), b S(p−pₙ)/(max(β,β_min)G) "
                 "(b: β_min 1e-3, b@x: β_min x), c S(p)/G, d S(p)/(max(β,1e-3)G); "
                 "hatched: fails the column/cantilever tests",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    parser.add_argument("--workdir", default="/tmp/ppp_checkerboard")
    parser.add_argument("--reuse", action="store_true", help="re-read finished runs")
    parser.add_argument("--variants", default="a,b,c,d,a~,a~2,b@0.01,b@0.03,b@0.1,b@0.3")
    parser.add_argument("--scenes", default="silo,mill")
    args = parser.parse_args()
    if args.child:
        scene, variant, out, *extra = args.child
        return child(scene, variant, Path(out), extra)
    workdir = Path(args.workdir)
    variants = args.variants.split(",")
    rows = [run_child(scene, variant, workdir, args.reuse) for scene in args.scenes.split(",") for variant in variants]
    tests = [run_tests(variant, workdir, args.reuse) for variant in variants if "~" not in variant]
    import platform

    import dolfinx

    record = {"command": " ".join(["python", *sys.argv]), "date": time.strftime("%Y-%m-%dT%H:%M:%S"),
              "machine": {"cpus": os.cpu_count(), "processor": platform.machine(), "mpi_processes": 1,
                          "dolfinx": dolfinx.__version__},
              "beta_floor": BETA_FLOOR, "sample_every_steps": SAMPLE_EVERY, "scenes": SCENES,
              "perturbed_baseline": PERTURBED, "results": rows, "tests": tests}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "ppp_checkerboard.json").write_text(json.dumps(record, indent=2) + "\n")
    chart([r for r in rows if "failed" not in r], RESULTS / "ppp_checkerboard.png",
          {t["variant"] for t in tests if t["failed"]})
    for t in tests:
        print(t)
    for r in rows:
        print({k: v for k, v in r.items() if k not in ("dir", "failed")} if "failed" not in r
              else f"{r['scene']} {r['variant']} FAILED")
    return 0


if __name__ == "__main__":
    sys.exit(main())
