"""Silo discharge: flow rate against cost over mesh sizes, and where a run's time goes.

1. Speed-accuracy: the quick silo's geometry (D 2 m, fill 2.5 m, outlet 0.24 m, gate opening at 0.5 s) at
   four mesh resolutions (`[mesh] size` / `fine_size` at the outlet: 0.1/0.04 to 0.035/0.014 m, each 1.4×
   finer than the last, 3 to 8.6 cells across the outlet radius), discharging long enough for a steady rate
   (`--end`, default 3 s: 2.5 s of discharge, the flow is established ~0.4 s after the opening; the summary's
   rate is a linear fit of the discharged volume over the second half of the discharge, 1.75-3 s), no fields
   or figures. Per run:
   nodes, steps, wall time, seconds per step by phase, remesh seconds per step, peak RSS, flow rate against
   its Beverloo band, volume change, and whether the rate is steady over the fitted window (the two halves
   of the window fitted separately).
2. Breakdown: `silo-quick` as-is (its default case, fields and figures included), plus any existing run
   summaries given with `--summary` (e.g. the paper's reference silo), in the same per-step terms.

Each run is a clean child process: this script re-invokes itself with `--child`, which runs the CLI's
`dolfinx-pfem run ...` in-process with two hooks: the step timings of every mesh are summed as its step is
destroyed (at each remesh and at the end), because a silo summary written before the fix of 2026-12-13 held the last mesh's
steps only; and each remesh's phases (gather, geometric remesh and its own split, transfer, distribute,
build, load) are summed, where the summary keeps only their total. The child's peak RSS is its own
`ru_maxrss` (from `wait4`). Run outputs go to `--workdir` (tqdm progress into `run.log` there).

    python3 benchmarks/silo_cost.py                                   # the sweep + silo-quick (~12 min)
    python3 benchmarks/silo_cost.py --summary /tmp/ref/run1/summary.json
    python3 benchmarks/silo_cost.py --reuse --summary ...             # re-read finished runs, re-chart
    python3 benchmarks/silo_cost.py --case dolfinx_pfem/cases/silo-quick-mu-i.toml --no-default \
        --workdir /tmp/silo_cost_mu_i --out benchmarks/results/silo_cost_mu_i.json    # the same sweep, μ(I)

Writes `benchmarks/results/silo_cost.json` and `silo_cost.png`.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

from refinement import refinement_table

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parent.parent
CASE = REPO / "dolfinx_pfem" / "cases" / "silo-quick.toml"
SIZES = ((0.1, 0.04), (0.07, 0.028), (0.05, 0.02), (0.035, 0.014))   # each 1.4× finer than the last
TOTALS = "timings_all_meshes.json"     # what the child's hook writes beside summary.json
REMESH_PARTS = {"remesh: geometric": ("remesh",), "remesh: distribute + build": ("distribute", "build"),
                "remesh: gather, transfer, load": ("gather", "transfer", "load")}
PHASE_ORDER = ("assemble", "solve", "material", "contact", "other")


# ------------------------------------------------------------------------------------------------ child
def child(argv: list[str]) -> int:
    """Run `dolfinx-pfem <argv>` in this process, summing every mesh's step timings (see the docstring)."""
    from dolfinx_pfem import cli, pfem, solver

    totals: dict = {"step": {}, "remesh": {}, "geometric": {}}
    destroy, remesh = solver.MixedStep.destroy, pfem.PfemDomain.remesh

    def add(total: dict, part: dict, suffix: str = "") -> None:
        for key, value in part.items():
            total[key + suffix] = total.get(key + suffix, 0) + value

    def destroy_and_count(self):
        add(totals["step"], self.timings.as_dict())
        destroy(self)

    def remesh_and_count(self):
        report = remesh(self)
        add(totals["remesh"], self.timings[-1], "_s")
        add(totals["geometric"], report.timings, "_s")
        return report

    solver.MixedStep.destroy = destroy_and_count
    pfem.PfemDomain.remesh = remesh_and_count
    status = cli.main(argv)
    out = Path(argv[argv.index("--out") + 1])
    from mpi4py import MPI

    if status == 0 and MPI.COMM_WORLD.rank == 0:
        (out / TOTALS).write_text(json.dumps(totals, indent=2) + "\n")
    return status


def launch(label: str, case: Path, overrides: list[str], outdir: Path) -> dict:
    """Run one case in a clean child process; returns its exit status, wall seconds and peak RSS."""
    outdir.mkdir(parents=True, exist_ok=True)
    argv = [sys.executable, str(Path(__file__).resolve()), "--child", "run", str(case), "--out", str(outdir)]
    for item in overrides:
        argv += ["--set", item]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH", "")) if p)
    start = time.perf_counter()
    with open(outdir / "run.log", "w") as log:
        process = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=REPO)
        _, status, usage = os.wait4(process.pid, 0)
        process.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - start
    print(f"{label}: exit {process.returncode}, {wall:.0f} s, peak RSS {usage.ru_maxrss / 1024:.0f} MB", flush=True)
    if process.returncode != 0:
        raise RuntimeError(f"{label} failed (exit {process.returncode}); see {outdir / 'run.log'}")
    return {"process_wall_s": wall, "peak_rss_mb": usage.ru_maxrss / 1024.0}


# ------------------------------------------------------------------------------------------------ reading runs
def _timeseries(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items() if v not in ("", None)} for row in csv.DictReader(f)]


def _fit(times: list[float], values: list[float]) -> float:
    n = len(times)
    if n < 2:
        return float("nan")
    mt, mv = sum(times) / n, sum(values) / n
    den = sum((t - mt) ** 2 for t in times)
    return sum((t - mt) * (v - mv) for t, v in zip(times, values)) / den if den > 0 else float("nan")


def steadiness(rows: list[dict], open_time: float, copies: int = 1) -> dict:
    """The summary's fit window (second half of the discharge) and the whole silo's rates fitted to each half of
    it, m³/s: `rows` are timeseries.csv's (the solved domain), `copies` of which make the silo (2 in plane strain,
    the half of a slot silo)."""
    after = [r for r in rows if r["time_s"] > open_time + 1e-9]
    if len(after) < 8:
        return {}
    t0, t1 = after[0]["time_s"], after[-1]["time_s"]
    late = [r for r in after if r["time_s"] >= t0 + 0.5 * (t1 - t0)]
    middle = late[0]["time_s"] + 0.5 * (late[-1]["time_s"] - late[0]["time_s"])
    halves = [[r for r in late if r["time_s"] <= middle], [r for r in late if r["time_s"] >= middle]]
    rates = [copies * _fit([r["time_s"] for r in h], [r["discharged_volume_m3"] for r in h]) for h in halves]
    return {"fit_window_s": [late[0]["time_s"], late[-1]["time_s"]], "fit_points": len(late),
            "rate_first_half_m3_s": rates[0], "rate_second_half_m3_s": rates[1],
            "half_to_half_change_rel": (rates[1] - rates[0]) / rates[0] if rates[0] else float("nan")}


def breakdown(summary_path: Path, label: str, kind: str, extra: dict | None = None) -> dict:
    """One run's record: size, cost per step by phase, flow rate, from its summary (and the hook's totals)."""
    rundir = summary_path.parent
    summary = json.loads(summary_path.read_text())
    case = tomllib.loads((rundir / "case.toml").read_text()) if (rundir / "case.toml").exists() else {}
    steps = int(summary["steps"])
    wall = float(summary["wall_time_s"])
    timings = summary.get("timings", {})
    step_timings = dict(timings.get("step", {}))
    source = "summary"
    hooked = json.loads((rundir / TOTALS).read_text()) if (rundir / TOTALS).exists() else None
    if hooked:
        step_timings = hooked["step"]
        source = "all meshes (benchmark hook)"
    timed_steps = int(step_timings.get("steps", 0))
    if source == "summary" and timed_steps != steps:
        source = f"summary: last mesh only ({timed_steps} of {steps} steps), per-step values sampled there"
    remesh = timings.get("remesh_s", timings.get("remesh", {}).get("total_s", 0.0))
    per_step = {k[:-2]: v / max(timed_steps, 1) for k, v in step_timings.items() if k.endswith("_s")}
    per_step["remesh"] = remesh / steps
    per_step["rest"] = max(wall / steps - sum(per_step.values()), 0.0)
    remesh_split = {}
    if hooked and hooked["remesh"]:
        count = max(int(summary.get("remeshes") or 0), 1)
        remesh_split = {"per_remesh_s": {k[:-2]: v / count for k, v in hooked["remesh"].items()},
                        "geometric_per_remesh_s": {k[:-2]: v / count for k, v in hooked["geometric"].items()},
                        "parts_seconds_per_step": {name: sum(hooked["remesh"].get(k + "_s", 0.0) for k in keys) / steps
                                                   for name, keys in REMESH_PARTS.items()}}
    rows = _timeseries(rundir / "timeseries.csv")
    open_time = case.get("silo", {}).get("outlet_open_time",
                                         (summary.get("confinement") or {}).get("time_s", float("nan")))
    mesh = case.get("mesh", {})
    model = summary.get("model") or case.get("case", {}).get("model", "axisymmetric")
    copies = 1 if model == "axisymmetric" else 2         # plane strain: the half of a slot silo
    rate = summary.get("volume_flow_rate_m3_s", float("nan"))
    band = summary.get("beverloo_band_m3_s", [float("nan")] * 2)
    record = {
        "label": label, "kind": kind, "dir": str(rundir),
        "case": case.get("case", {}).get("name"), "description": case.get("case", {}).get("description"),
        "size_m": mesh.get("size"), "fine_size_m": mesh.get("fine_size"),
        "outlet_diameter_m": case.get("silo", {}).get("outlet_diameter"), "end_s": summary.get("time_s"),
        "nodes": summary["nodes"], "nodes_first_output": int(rows[0]["nodes"]) if rows else None,
        "steps": steps, "remeshes": summary.get("remeshes"), "wall_time_s": wall,
        "seconds_per_step": wall / steps, "phase_seconds_per_step": per_step, "timings_source": source,
        "remesh_split": remesh_split,
        "linear_solves_per_step": step_timings.get("linear_solves", 0) / max(timed_steps, 1),
        "peak_rss_mb": None,
        "volume_flow_rate_m3_s": rate, "beverloo_band_m3_s": band,
        "in_beverloo_band": bool(band[0] <= rate <= band[1]) if rate == rate else None,
        "discharged_volume_m3": summary.get("discharged_volume_m3"),
        "volume_change_rel": summary.get("volume_change_rel"),
        "steadiness": steadiness(rows, open_time, copies) if rows and open_time == open_time else {},
    }
    record.update(extra or {})
    return record


def convergence(sweep: list[dict]) -> dict:
    """Relative change of the flow rate between successive sizes (coarse to fine), and the observed order."""
    rows = sorted(sweep, key=lambda r: -r["size_m"])
    table = refinement_table([r["size_m"] for r in rows], [r["volume_flow_rate_m3_s"] for r in rows])
    out = {"successive": [{"from_nodes": a["nodes_first_output"], "to_nodes": b["nodes_first_output"],
                           "size_ratio": change["size_ratio"], "rate_change_rel": change["change_rel"]}
                          for a, b, change in zip(rows, rows[1:], table["successive"])]}
    out.update({key: table[key] for key in ("monotone", "contracting", "observed_order") if key in table})
    if "richardson_value" in table:
        out["richardson_rate_m3_s"] = table["richardson_value"]
    return out


# ------------------------------------------------------------------------------------------------ chart
def chart(runs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.6), gridspec_kw={"width_ratios": [1, 1.25]})
    sweep = sorted((r for r in runs if r["kind"] == "sweep"), key=lambda r: r["wall_time_s"])
    same = [r for r in runs if r["kind"] in ("sweep", "default")]
    if same:
        low, high = same[0]["beverloo_band_m3_s"]
        left.axhspan(low, high, color="C2", alpha=0.18, label=f"Beverloo band, outlet {same[0]['outlet_diameter_m']} m")
    if sweep:
        left.semilogx([r["wall_time_s"] for r in sweep], [r["volume_flow_rate_m3_s"] for r in sweep], "k-o",
                      label=f"mesh sweep (discharge to t = {sweep[0]['end_s']:g} s)")
        for k, r in enumerate(sweep):
            last = k == len(sweep) - 1
            left.annotate(f"{r['nodes_first_output']:,} nodes\nh {r['size_m']:g} / {r['fine_size_m']:g} m",
                          (r["wall_time_s"], r["volume_flow_rate_m3_s"]), textcoords="offset points",
                          xytext=(-8, -4) if last else (6, -6), ha="right" if last else "left", va="top",
                          fontsize=7)
        left.margins(x=0.12, y=0.12)
    for r in runs:
        if r["kind"] == "default":
            left.semilogx([r["wall_time_s"]], [r["volume_flow_rate_m3_s"]], "s", color="C1",
                          label=f"silo-quick as-is (t = {r['end_s']:g} s)")
            left.annotate(f"{r['nodes_first_output']:,} nodes", (r["wall_time_s"], r["volume_flow_rate_m3_s"]),
                          textcoords="offset points", xytext=(6, -10), fontsize=7)
    left.set_xlabel("wall time of the run (s, one process)")
    left.set_ylabel("volume flow rate (m³/s)")
    left.grid(True, which="both", alpha=0.3)
    left.legend(fontsize=7, loc="best")
    left.set_title("speed-accuracy: quick-silo geometry", fontsize=9)

    phases = [p for p in PHASE_ORDER if any(p in r["phase_seconds_per_step"] for r in runs)]
    phases += sorted({p for r in runs for p in r["phase_seconds_per_step"]} - set(phases) - {"remesh", "rest"})
    phases += ["remesh", *REMESH_PARTS, "rest"]
    colours = {"assemble": "C0", "solve": "C1", "material": "C2", "contact": "C4", "other": "C3", "remesh": "C9",
               "remesh: geometric": "C5", "remesh: distribute + build": "C6", "remesh: gather, transfer, load": "C8",
               "rest": "C7"}
    ordered = sorted(runs, key=lambda r: ({"sweep": 0, "default": 1}.get(r["kind"], 2), r["nodes"]))
    labels = [f"{r['label']}\n{r['nodes_first_output'] or r['nodes']:,} nodes" for r in ordered]

    def value(r: dict, phase: str) -> float:
        parts = (r.get("remesh_split") or {}).get("parts_seconds_per_step")
        if phase == "remesh":
            return 0.0 if parts else r["phase_seconds_per_step"].get("remesh", 0.0)
        if phase in REMESH_PARTS:
            return parts.get(phase, 0.0) if parts else 0.0
        return r["phase_seconds_per_step"].get(phase, 0.0)

    bottoms = [0.0] * len(ordered)
    for i, phase in enumerate(phases):
        values = [1e3 * value(r, phase) for r in ordered]
        if not any(values):
            continue
        right.bar(range(len(ordered)), values, bottom=bottoms, color=colours.get(phase, f"C{i % 10}"),
                  hatch="//" if phase.startswith("remesh") else None, edgecolor="white", linewidth=0.3,
                  label={"rest": "rest (setup, output, checks)", "remesh": "remesh (no split known)"}.get(phase, phase))
        bottoms = [b + v for b, v in zip(bottoms, values)]
    right.set_ylim(0, 1.45 * max(bottoms, default=1.0))
    for i, r in enumerate(ordered):
        note = "*" if "last mesh only" in r["timings_source"] else ""
        right.text(i, bottoms[i], f"{bottoms[i]:.0f}{note}", ha="center", va="bottom", fontsize=7)
    right.set_xticks(range(len(ordered)))
    right.set_xticklabels(labels, fontsize=7)
    right.set_ylabel("wall time per step (ms)")
    right.legend(fontsize=7, loc="upper left", ncol=2)
    right.grid(True, axis="y", alpha=0.3)
    title = "time per step by phase"
    if any("last mesh only" in r["timings_source"] for r in ordered):
        title += " (* phases from the summary's last mesh)"
    right.set_title(title, fontsize=9)
    fig.suptitle("dolfinx-pfem silo discharge cost, MUMPS LU, the sweep in one process", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ------------------------------------------------------------------------------------------------ main
def table(runs: list[dict]) -> str:
    phases = [p for p in PHASE_ORDER if any(p in r["phase_seconds_per_step"] for r in runs)] + ["remesh", "rest"]
    head = ("| run | nodes | steps | wall s | ms/step | " + " / ".join(phases) + " ms/step | RSS MB | "
            "Q m³/s | Beverloo band m³/s | ΔV/V |")
    lines = [head, "|" + "---|" * 10]
    for r in runs:
        p = r["phase_seconds_per_step"]
        rss = f"{r['peak_rss_mb']:.0f}" if r["peak_rss_mb"] else "–"
        star = "*" if "last mesh only" in r["timings_source"] else ""
        lines.append(f"| {r['label']} | {r['nodes_first_output'] or r['nodes']:,} | {r['steps']:,} | "
                     f"{r['wall_time_s']:.0f} | {1e3 * r['seconds_per_step']:.1f} | "
                     + " / ".join(f"{1e3 * p.get(k, 0.0):.1f}" for k in phases) + f"{star} | {rss} | "
                     f"{r['volume_flow_rate_m3_s']:.4f} | {r['beverloo_band_m3_s'][0]:.4f}–"
                     f"{r['beverloo_band_m3_s'][1]:.4f} | {r['volume_change_rel']:.1e} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--child":
        return child(argv[1:])
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", nargs="*", default=[f"{a}:{b}" for a, b in SIZES], metavar="SIZE:FINE",
                        help="mesh sizes of the sweep, [mesh] size:fine_size in m")
    parser.add_argument("--end", type=float, default=3.0, help="[time] end of the sweep's runs, s")
    parser.add_argument("--no-default", action="store_true", help="skip silo-quick as-is")
    parser.add_argument("--summary", type=Path, nargs="*", default=[], metavar="PATH",
                        help="existing run summaries (summary.json) to add to the breakdown")
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/silo_cost"), help="where the runs write")
    parser.add_argument("--reuse", action="store_true", help="read finished runs in --workdir, do not rerun")
    parser.add_argument("--out", type=Path, default=RESULTS / "silo_cost.json")
    parser.add_argument("--case", type=Path, default=CASE,
                        help="the silo case swept (default dolfinx_pfem/cases/silo-quick.toml)")
    args = parser.parse_args(argv)

    jobs = []
    for item in args.sizes:
        size, fine = (float(v) for v in item.split(":"))
        label = f"h {size:g}/{fine:g}"
        overrides = [f"mesh.size={size}", f"mesh.fine_size={fine}", f"time.end={args.end}", "output.fields=false",
                     "output.figures=false"]
        jobs.append((label, "sweep", overrides, args.workdir / f"sweep_{size:g}_{fine:g}"))
    if not args.no_default:
        jobs.append(("silo-quick", "default", [], args.workdir / "silo-quick"))
    runs = []
    for label, kind, overrides, outdir in jobs:
        extra = {"overrides": overrides}
        stats = outdir / "process.json"
        if not (args.reuse and stats.exists() and (outdir / "summary.json").exists()):
            process = launch(label, args.case, overrides, outdir)
            stats.write_text(json.dumps(process) + "\n")
        extra.update(json.loads(stats.read_text()))
        runs.append(breakdown(outdir / "summary.json", label, kind, extra))
    for path in args.summary:
        if not path.exists():
            print(f"--summary {path}: not there (yet); skipped", flush=True)
            continue
        case = tomllib.loads((path.parent / "case.toml").read_text()) if (path.parent / "case.toml").exists() else {}
        label = case.get("case", {}).get("name", path.parent.name)
        ranks = json.loads(path.read_text()).get("ranks")       # summaries before 2026-12-17 lack it
        runs.append(breakdown(path, f"{label} ({ranks} ranks)" if ranks else label, "given"))

    sweep = [r for r in runs if r["kind"] == "sweep"]
    results = {"runs": runs, "convergence": convergence(sweep) if len(sweep) >= 2 else {}}
    print(table(runs))
    for r in runs:
        split = (r.get("remesh_split") or {}).get("per_remesh_s")
        if split:
            print(f"{r['label']}: {r['remeshes']} remeshes, ms per remesh: "
                  + ", ".join(f"{k} {1e3 * v:.1f}" for k, v in split.items()))
    for c in results["convergence"].get("successive", []):
        print(f"flow rate {c['from_nodes']} -> {c['to_nodes']} nodes: {100 * c['rate_change_rel']:+.1f} %")

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from record import write_record

    if write_record(args.out, [results]):
        chart(runs, args.out.with_suffix(".png"))
        print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
