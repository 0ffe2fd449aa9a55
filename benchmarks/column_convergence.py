"""Column collapse: the runout under mesh refinement, law by law, against Lube et al. and the Kratos μ(I) run.

The lab column of `dolfinx_pfem/cases/column.toml` (0.2 m wide sand on a rough floor, plane strain) at aspect ratios
a = H/L0 = 0.5, 1 and 2 (heights 0.1, 0.2, 0.4 m) on three uniform meshes (`[mesh] size` 10, 7 and 5 mm,
each 1.4× finer than the last), for each law: Drucker–Prager (`column`) and μ(I) (`column-mu-i`, with
`--nonlocal-amplitude` A for the nonlocal fluidity law; 0 runs the local law). Each run stops once at rest
(by t = 2 s at the latest; a run still moving then is flagged `at_rest: false`).
Per run: the normalised runout ΔL/L0, the final height over H, nodes, steps and wall time; per (law, a): the
successive changes, the observed order and the Richardson value (`refinement.py`), and the comparison with
Lube et al.'s quasi-2-D collapses (Phys. Rev. E 2005: ΔL/L0 = 1.2 a, compared for a ≤ 1) and, at a = 2, with
the Kratos PFEM μ(I) runout (2.80 at h = 5 mm, 2.85 at 2.5 mm).

    python3 benchmarks/column_convergence.py                      # both laws, ~40 min on 2 cores
    python3 benchmarks/column_convergence.py --reuse               # re-read finished runs, re-chart

Writes `benchmarks/results/column_convergence.json` and `.png`; runs go to `--workdir`.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from dolfinx_pfem.analytic import collapse_runout
from record import write_record
from refinement import refinement_table

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parent.parent
SIZES = (0.01, 0.007, 0.005)
ASPECTS = (0.5, 1.0, 2.0)
WIDTH = 0.2
LAWS = {"drucker_prager": "column", "mu_i": "column-mu-i"}
KRATOS_MU_I_AT_2 = {0.005: 2.80, 0.0025: 2.85}


def lube_runout(aspect: float) -> float:
    """ΔL/L0 of Lube et al.'s quasi-2-D columns: 1.2 a (the low end of `analytic.collapse_runout`'s band)."""
    return collapse_runout(aspect, axisymmetric=False)["low"]


def run_one(law: str, aspect: float, size: float, amplitude: float, workdir: Path, reuse: bool) -> dict:
    """One column run in a child process (the CLI); returns its headline numbers."""
    outdir = workdir / f"{law}_a{aspect:g}_h{size:g}"
    overrides = [f"column.height={aspect * WIDTH}", f"column.width={WIDTH}", f"mesh.size={size}",
                 f"mesh.fine_size={size}", "time.end=2.0", "output.fields=false", "output.figures=false"]
    if law == "mu_i":
        overrides.append(f"material.nonlocal_amplitude={amplitude}")
    if not (reuse and (outdir / "summary.json").exists()):
        outdir.mkdir(parents=True, exist_ok=True)
        argv = [sys.executable, "-m", "dolfinx_pfem.cli", "run", LAWS[law], "--out", str(outdir)]
        for item in overrides:
            argv += ["--set", item]
        env = dict(os.environ, PYTHONPATH=str(REPO))
        (outdir / "summary.json").unlink(missing_ok=True)
        with open(outdir / "run.log", "w") as log:
            subprocess.run(argv, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=REPO)
    row = {"law": law, "aspect_ratio": aspect, "size_m": size,
           "nonlocal_amplitude": amplitude if law == "mu_i" else None}
    if not (outdir / "summary.json").exists():       # the run stopped on an error: keep its last line
        lines = [line for line in (outdir / "run.log").read_text().replace("\r", "\n").splitlines() if line.strip()]
        return {**row, "failed": lines[-1] if lines else "no output"}
    summary = json.loads((outdir / "summary.json").read_text())
    return {**row, "runout_normalised": summary["runout_normalised"], "final_height_over_initial":
            summary["final_height_over_initial"], "at_rest": summary["at_rest"], "nodes": summary["nodes"],
            "steps": summary["steps"], "wall_time_s": summary["wall_time_s"]}


def tables(runs: list[dict]) -> list[dict]:
    """Per (law, a): the refinement table of the runout and its distance from Lube's 1.2 a."""
    out = []
    for law in LAWS:
        for aspect in ASPECTS:
            rows = [r for r in runs if r["law"] == law and r["aspect_ratio"] == aspect and "failed" not in r]
            if len(rows) < 2:
                continue
            table = refinement_table([r["size_m"] for r in rows], [r["runout_normalised"] for r in rows])
            finest = table["values"][-1]
            table.update(law=law, aspect_ratio=aspect)
            if aspect <= 1.0:
                table.update(lube_runout=lube_runout(aspect), finest_over_lube=finest / lube_runout(aspect))
            if aspect == 2.0:
                table.update(kratos_mu_i_runout=KRATOS_MU_I_AT_2,
                             finest_over_kratos_5mm=finest / KRATOS_MU_I_AT_2[0.005])
            out.append(table)
    return out


def chart(runs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(ASPECTS), figsize=(4.2 * len(ASPECTS), 3.8), sharey=False)
    for ax, aspect in zip(axes, ASPECTS):
        for law, style in (("drucker_prager", "k-o"), ("mu_i", "C0-s")):
            rows = sorted((r for r in runs if r["law"] == law and r["aspect_ratio"] == aspect and "failed" not in r),
                          key=lambda r: r["size_m"])
            if rows:
                ax.plot([1e3 * r["size_m"] for r in rows], [r["runout_normalised"] for r in rows], style,
                        label="Drucker–Prager" if law == "drucker_prager" else "μ(I)")
        if aspect <= 1.0:
            band = lube_runout(aspect)
            ax.axhspan(0.85 * band, 1.15 * band, color="C2", alpha=0.2, label="Lube et al. 1.2 a ± 15 %")
        else:
            ax.plot([1e3 * h for h in KRATOS_MU_I_AT_2], list(KRATOS_MU_I_AT_2.values()), "C3^",
                    label="Kratos PFEM μ(I)")
        ax.set_xlabel("mesh size (mm)")
        ax.set_title(f"a = {aspect:g}")
        ax.invert_xaxis()
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("runout ΔL/L0")
    fig.suptitle("Column collapse: runout under mesh refinement", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--laws", nargs="+", default=list(LAWS), choices=list(LAWS))
    parser.add_argument("--aspects", type=float, nargs="+", default=list(ASPECTS))
    parser.add_argument("--sizes", type=float, nargs="+", default=list(SIZES))
    parser.add_argument("--nonlocal-amplitude", type=float, default=0.48, help="A of the μ(I) runs (0: local)")
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/column_convergence"))
    parser.add_argument("--reuse", action="store_true", help="read finished runs in --workdir, do not rerun")
    parser.add_argument("--out", type=Path, default=RESULTS / "column_convergence.json")
    args = parser.parse_args(argv)
    runs = []
    for law in args.laws:
        for aspect in args.aspects:
            for size in args.sizes:
                row = run_one(law, aspect, size, args.nonlocal_amplitude, args.workdir, args.reuse)
                runs.append(row)
                outcome = (f"failed: {row['failed']}" if "failed" in row else f"runout {row['runout_normalised']:.3f} "
                           f"({row['nodes']} nodes, {row['wall_time_s']:.0f} s, at rest: {row['at_rest']})")
                print(f"{law:14s} a {aspect:g} h {1e3 * size:g} mm: {outcome}", flush=True)
    results = {"runs": runs, "refinement": tables(runs)}
    for table in results["refinement"]:
        changes = ", ".join(f"{100 * c['change_rel']:+.1f} %" for c in table["successive"])
        reference = (f"finest/Lube {table['finest_over_lube']:.2f}" if "finest_over_lube" in table else
                     f"finest/Kratos {table.get('finest_over_kratos_5mm', float('nan')):.2f}")
        print(f"{table['law']:14s} a {table['aspect_ratio']:g}: changes {changes}; {reference}; "
              f"order {table.get('observed_order', float('nan')):.2f}")
    if write_record(args.out, [results]):
        chart(runs, args.out.with_suffix(".png"))
        print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
