"""The column scene end to end on tiny columns (0.1 m × 0.1 m, 8 elements across, ~100 nodes).

A sand-like column (b1 = 0.75: φ = 32° in plane strain, cohesionless) collapses against a smooth back
wall onto a rough floor (Coulomb μ = 0.5, Nitsche contact, no Dirichlet floor) with PFEM remeshing,
and is run until the scene declares it at rest. At rest the floor carries the weight and the floor's
friction balances the wall's thrust; the volume is kept; the deposit is statically admissible.
A very frictional column keeps its shape while a weak one spreads. Runs serially and under
`mpirun -n 2` (the CLI test serially only).
"""

import json
import math
import signal
import subprocess
import sys
import time

import pytest

from dolfinx_pfem import scenes
from dolfinx_pfem.config import load_case
from dolfinx_pfem.errors import ConfigError

TINY = ["column.width=0.1", "column.height=0.1", "column.floor_friction=0.5", "mesh.size=0.0125",
        "mesh.fine_size=0.0125", "solver.scheme=implex", "time.max_dt=2e-3", "output.every=0.02"]


@pytest.mark.parametrize("scheme", ["implex", "implicit"])
def test_tiny_collapse_comes_to_rest_and_writes_its_outputs(shared_tmp, scheme):
    """Run until the scene declares rest (measured, serial: Impl-Ex at rest at t = 0.52 s, 264 steps, 52 remeshes,
    3 s; implicit at 0.48 s, 323 steps, 64 remeshes, 11 s). At rest the floor's normal force equals the weight
    within 1 % (measured 1e-8 both), its tangential force equals the wall's thrust within 1 % of the weight
    (horizontal equilibrium; measured to 1e-6 N of 32-33 N/m), the volume changes by < 0.5 % (measured −0.32 %,
    −0.18 %: the updated-Lagrangian mesh motion, O(Δt); the remeshes add < 1e-16), penetration < 1 % of h
    (measured 1e-5), and the deposit is statically admissible: its mean slope H∞/L∞ is below tan φ = 0.62
    (measured (L∞ − L0)/L0 = 1.06, 0.93 on this coarse 8-element column; H∞/L∞ = 0.42, 0.46)."""
    case = load_case("column", TINY + [f"solver.scheme={scheme}", "time.end=1.0"])
    scenes.validate(case)
    summary = scenes.run(case, shared_tmp)
    for name in ("summary.json", "timeseries.csv", "outlines.csv", "fields.pvd", "pressure.pvd",
                 "deposit_profiles.png", "runout.png", "deposit_pressure.png"):
        assert (shared_tmp / name).exists(), name
    written = json.loads((shared_tmp / "summary.json").read_text())
    for key in ("runout_m", "runout_normalised", "final_height_m", "volume_change_rel", "nodes", "steps",
                "remeshes", "wall_time_s", "timings", "stopped_because"):
        assert key in written, key
    assert written["steps"] == summary["steps"] > 0 and summary["remeshes"] > 0

    assert summary["at_rest"], summary["stopped_because"]
    assert summary["time_s"] < 1.0
    weight = summary["weight_n"]
    assert summary["floor_normal_force_n"] == pytest.approx(weight, rel=0.01)
    assert abs(summary["floor_tangential_force_n"] - summary["wall_force_n"]) < 0.01 * weight
    assert abs(summary["volume_change_rel"]) < 5e-3
    assert abs(summary["volume_ledger"]["changed_by_remeshing_m3"]) < 1e-9 * summary["volume_ledger"]["initial_m3"]
    assert summary["floor_penetration_over_size"] < 0.01

    width = case.column.width
    assert summary["runout_m"] > width and summary["final_height_m"] < case.column.height
    tan_phi = math.tan(math.asin(case.material.friction / math.sqrt(2.0)))
    assert summary["final_height_m"] / summary["runout_m"] < tan_phi
    # the time series ends where the summary does
    rows = (shared_tmp / "timeseries.csv").read_text().strip().splitlines()
    assert len(rows) - 1 == round(summary["time_s"] / case.output.every)
    assert float(rows[-1].split(",")[5]) == pytest.approx(summary["runout_m"], rel=1e-6)


def test_axisymmetric_collapse_carries_its_weight(shared_tmp):
    """The same column as a cylinder (r ≤ 0.1 m) about the axis, Impl-Ex with max_dt = 5e-4 s (the volume error is
    O(Δt): measured −1.1 % at 2e-3 s, −0.21 % here): at rest (t = 0.46 s) the floor carries the weight within 1 %
    (measured 1e-8), penetration < 1.5 % of h (measured 1.06 %; 0.76 % with Nitsche's h the cell diameter instead
    of `forms.contact.nitsche_size`, a different collapse: runout 0.89 against 0.91), and the cylinder has spread
    (measured ΔR/R0 = 0.89, H∞/H0 = 0.68)."""
    case = load_case("column", TINY + ["case.model=axisymmetric", "time.max_dt=5e-4", "time.end=1.0",
                                       "output.fields=false", "output.figures=false"])
    summary = scenes.run(case, shared_tmp)
    assert summary["at_rest"], summary["stopped_because"]
    assert summary["floor_normal_force_n"] == pytest.approx(summary["weight_n"], rel=0.01)
    assert summary["floor_penetration_over_size"] < 0.015
    assert abs(summary["volume_change_rel"]) < 5e-3
    assert summary["runout_normalised"] > 0.5 and summary["final_height_over_initial"] < 0.9


def test_frictional_column_keeps_its_shape_and_a_weak_one_spreads(shared_tmp):
    """0.2 s of collapse (Impl-Ex), cohesionless, same floor: b1 = 1.4 (φ = 82° in plane strain) loses only a thin
    wedge at its free face, (L − L0)/L0 < 0.05 and H > 0.98 H0 (measured 0.007, 0.9999); b1 = 0.3 (φ = 12°) has
    run out past (L − L0)/L0 = 1 already (measured 1.25) and is far from rest."""
    results = {}
    for friction in (1.4, 0.3):
        case = load_case("column", TINY + ["time.end=0.2", f"material.friction={friction}",
                                           "output.fields=false", "output.figures=false"])
        results[friction] = scenes.run(case, shared_tmp / f"b1_{friction}")
    strong, weak = results[1.4], results[0.3]
    assert strong["runout_normalised"] < 0.05
    assert strong["final_height_over_initial"] > 0.98
    assert weak["runout_normalised"] > 1.0
    assert weak["final_height_over_initial"] < 0.9
    assert not weak["at_rest"] and weak["stopped_because"].startswith("end time")


def test_too_coarse_a_mesh_is_refused():
    case = load_case("column", TINY + ["mesh.size=0.05", "mesh.fine_size=0.05"])
    with pytest.raises(ConfigError, match=r"\[mesh\] size = 0.05 m .*\[column\] width = 0.1 m"):
        scenes.validate(case)


def test_the_case_file_is_valid():
    case = load_case("column")
    scenes.validate(case)
    assert case.scene == "column" and case.model == "plane_strain"
    assert case.column.width / case.mesh.size >= 20


@pytest.mark.serial
def test_cli_run_writes_the_run_directory(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "dolfinx_pfem", "run", "column", "--out", str(out)]
    for item in TINY + ["time.end=0.04", "output.fields=false", "output.figures=false"]:
        args += ["--set", item]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (out / "case.toml").exists() and (out / "summary.json").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scene"] == "column" and summary["steps"] > 0
    assert "width = 0.1" in (out / "case.toml").read_text()


@pytest.mark.serial
def test_interrupted_collapse_resumes_to_the_same_rest(resumed_against_reference):
    """The tiny collapse checkpointed once at a remesh after 0.1 s, interrupted at 0.25 s and resumed: it comes to
    rest at the uninterrupted run's time with its summary, time series and outlines to the last digit (one process
    is deterministic), so the rest test's peak and the records so far came back from the checkpoint."""
    reference, summary, resumed_at, differences = resumed_against_reference(
        "column", TINY + ["time.end=1.0", "output.fields=false"], checkpoint_after=0.1, interrupt_after=0.25)
    assert summary["resumed_from_s"] == [resumed_at] and 0.1 < resumed_at < 0.25
    assert summary["at_rest"] and summary["time_s"] == reference["time_s"]
    assert differences == []


@pytest.mark.serial
@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT"])
def test_a_signal_stops_the_collapse_at_a_checkpoint_and_resume_finishes_it(tmp_path, run_differences, name):
    """SIGTERM, or SIGINT (Ctrl-C), to `dolfinx-pfem run` of the tiny collapse once it has recorded 0.1 s: it
    finishes the steps to its next remesh, writes a checkpoint there, its summary so far (stopped_because "signal
    …", not at rest) and its figures, says how to resume, and exits with 128 + the signal's number; `dolfinx-pfem
    resume` then comes to rest with the uninterrupted run's summary and tables to the last digit."""
    from dolfinx_pfem import checkpoint

    number = getattr(signal, name)
    overrides = TINY + ["time.end=1.0", "output.fields=false"]
    scenes.run(load_case("column", overrides), tmp_path / "reference")
    out = tmp_path / "stopped"
    args = [sys.executable, "-m", "dolfinx_pfem", "run", "column", "--out", str(out)]
    for item in overrides:
        args += ["--set", item]
    rows, log = out / "timeseries.csv", tmp_path / "stderr.txt"
    with open(log, "w") as stderr:
        process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=stderr, text=True)
        deadline = time.monotonic() + 300
        while process.poll() is None and time.monotonic() < deadline:
            if rows.is_file() and len(rows.read_text().splitlines()) > 5:    # the header and 0.02 ... 0.1 s
                break
            time.sleep(0.02)
        process.send_signal(number)
        process.wait(timeout=300)
    message = log.read_text()
    assert process.returncode == 128 + number, message[-2000:]
    assert f"dolfinx-pfem resume {out}" in message and "Traceback" not in message
    stopped = json.loads((out / "summary.json").read_text())
    assert stopped["stopped_because"].startswith(f"signal {name} at t = ") and not stopped["at_rest"]
    assert 0.1 <= stopped["time_s"] < 0.5 and stopped["figures"]
    assert (out / checkpoint.NAME).is_file()

    resumed = subprocess.run([sys.executable, "-m", "dolfinx_pfem", "resume", str(out)], capture_output=True,
                             text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert run_differences(tmp_path / "reference", out) == []
    assert not (out / checkpoint.NAME).exists()
