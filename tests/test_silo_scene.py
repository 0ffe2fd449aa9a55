"""The silo scene end to end on a tiny fill: outputs exist and the confinement stage obeys statics.

A silo filled gradually against a rough wall (μ = 0.6, frictional Nitsche contact) comes to rest with
the floor and the wall together carrying its weight, and the wall pressure follows Janssen's law with
the lateral pressure ratio K read from the fill's own stresses. Runs serially and under `mpirun -n 2`.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem import scenes
from dolfinx_pfem.scenes.silo import report as silo_report
from dolfinx_pfem.config import case_to_toml, load_case

# Filled over 0.15 s, then 0.15 s to settle before the gate opens at 0.3 s.
TINY = ["silo.diameter=1.0", "silo.fill_height=1.0", "silo.outlet_diameter=0.2", "silo.outlet_edge_radius=0.01",
        "silo.fill_time=0.15",
        "mesh.size=0.1", "mesh.fine_size=0.05", "time.end=0.3", "silo.outlet_open_time=0.3", "output.every=0.1"]


def _discharge_of_half_a_slot_silo(model):
    """discharge_summary of a synthetic run: the gate opens at 0.3 s and the solved domain loses 0.02 m³/s
    (m² s⁻¹ per metre of depth in plane strain) until 0.7 s, 0.008 in all; the domain holds 0.5 at the end."""
    from types import SimpleNamespace

    from dolfinx_pfem.pfem import VolumeLedger
    from dolfinx_pfem.scenes.silo import driver as silo

    case = load_case("silo-quick", TINY + [f"case.model={model}", "material.density=2000.0"])
    times = 0.3 + 0.05 * np.arange(9)
    history = [{"time_s": t, "discharged_volume_m3": 0.02 * (t - 0.3), "max_velocity_m_s": 1.0,
                "max_penetration_m": 1e-5} for t in times]
    domain = SimpleNamespace(ledger=VolumeLedger(initial=0.508, sinks=0.008), step=SimpleNamespace(volume=lambda: 0.5))
    return silo.discharge_summary(case, domain, history)


def test_plane_strain_summary_reports_the_whole_slot_silo():
    """The plane-strain domain is the half x ≥ 0 of the slot silo: the whole silo loses twice the half's
    0.02 m³/s per metre, 0.04 m³ s⁻¹ m⁻¹ (80 kg s⁻¹ m⁻¹ at 2000 kg/m³), 0.016 m³/m in all; the axisymmetric
    (r, z) section stands for the whole revolution already."""
    whole = _discharge_of_half_a_slot_silo("plane_strain")
    assert whole["volume_flow_rate_m3_s"] == pytest.approx(0.04, rel=1e-9)
    assert whole["mass_flow_rate_kg_s"] == pytest.approx(80.0, rel=1e-9)
    assert whole["discharged_volume_m3"] == pytest.approx(0.016, rel=1e-12)
    ledger = whole["volume_ledger"]
    assert (ledger["initial_m3"], ledger["current_m3"], ledger["removed_through_sinks_m3"]) == \
        pytest.approx((1.016, 1.0, 0.016), rel=1e-12)
    revolved = _discharge_of_half_a_slot_silo("axisymmetric")
    assert revolved["volume_flow_rate_m3_s"] == pytest.approx(0.02, rel=1e-9)
    assert revolved["mass_flow_rate_kg_s"] == pytest.approx(40.0, rel=1e-9)
    assert revolved["discharged_volume_m3"] == pytest.approx(0.008, rel=1e-12)


# The implicit scheme's stick/slip path under MPI depends on round-off (MUMPS): identical `mpirun -n 2` runs gave
# floor + wall = 0.9994, 1.0145 and 0.978 of the weight (still settling at 0.3 s), so it is checked serially only.
@pytest.mark.parametrize("scheme", ["implex", pytest.param("implicit", marks=pytest.mark.serial)])
def test_tiny_silo_confinement(shared_tmp, scheme):
    # Implicit: semi-smooth Newton stalls at ~1.2e-6 of the weight on the wall's stick/slip switches. It also
    # settles later: floor + wall = 1.025 of the weight at 0.3 s, still ringing, 0.998 at 0.45 s (serial, measured
    # with the continuity equation's volume correction; 0.9994 at 0.3 s without it).
    settle = ["time.end=0.45", "silo.outlet_open_time=0.45"] if scheme == "implicit" else []
    case = load_case("silo-quick", TINY + [f"solver.scheme={scheme}", "solver.tolerance=1e-5", *settle])
    scenes.validate(case)
    summary = scenes.run(case, shared_tmp)
    for name in ("summary.json", "timeseries.csv", "wall_pressure.csv", "fields.pvd", "pressure.pvd",
                 "wall_pressure.png", "pressure_field.png"):
        assert (shared_tmp / name).exists(), name
    confinement = summary["confinement"]
    balance = confinement["bottom_force_over_weight"] + confinement["wall_force_over_weight"]
    # At rest, statics: floor + wall = weight. Impl-Ex settles the same way on any partition (measured 1e-4). The
    # implicit scheme's stick/slip path depends on round-off under MPI (MUMPS): two identical `mpirun -n 2` runs
    # gave 0.9994 and 1.0145, the latter still settling (kinetic energy 30× higher); serially 0.9994.
    assert balance == pytest.approx(1.0, abs=2e-3 if scheme == "implex" else 0.02)
    assert 0.2 < confinement["wall_force_over_weight"] < 0.8, "μ = 0.6: the wall carries part of the weight"
    assert 0.6 < confinement["lateral_pressure_ratio"] < 0.9                          # measured 0.83-0.84
    assert confinement["wall_pressure_rms_dev_rel"] < 0.15                            # Janssen, measured 6 %
    assert abs(confinement["volume_change_rel"]) < 1e-3
    # No node deeper than 1 % of the 5 cm outlet cells in a tool at any output time (measured 5e-5 m Impl-Ex,
    # 1.4e-4 m implicit).
    assert 0.0 < summary["max_penetration_m"] < 5e-4
    assert summary["discharged_volume_m3"] == 0.0
    assert summary["not_modelled"] == [], "the run stops at the outlet opening time: nothing left out"
    written = json.loads((shared_tmp / "summary.json").read_text())
    assert written["steps"] == summary["steps"] > 0
    assert written["ranks"] == MPI.COMM_WORLD.size


def test_frictionless_fill_on_a_smooth_wall_is_hydrostatic(tmp_path_factory):
    """b1 = 0, b2 = 0 (no shear strength) against a smooth wall: a liquid at rest, so the wall pressure is exactly
    ρ g (H − z) (K = 1) and the floor carries the whole weight. It needs the node on the axis to be held by the
    gate (the axisymmetric contact weight 2π r̃, `contact.ContactState`) and the wall-floor corner node by both
    tools (`tools.ToolSet` corners): without either, that node sank into the floor and an element inverted."""
    out = tmp_path_factory.mktemp("hydrostatic") if MPI.COMM_WORLD.rank == 0 else None
    out = MPI.COMM_WORLD.bcast(out, root=0)
    case = load_case("silo-quick", TINY + ["material.friction=0.0", "silo.wall_friction=0.0"])
    confinement = scenes.run(case, out)["confinement"]
    # Measured the same serially and under `mpirun -n 2`: 1 + 1e-8, K = 1 + 1e-9, 0.23 %, 1.3 mm/s.
    assert confinement["bottom_force_over_weight"] == pytest.approx(1.0, abs=1e-3)
    assert confinement["lateral_pressure_ratio"] == pytest.approx(1.0, abs=0.01)
    assert confinement["wall_pressure_rms_dev_rel"] < 0.01
    assert confinement["max_velocity_m_s"] < 0.01, "at rest"


# 0.24 m outlet with 0.04 m cells (3 across its radius): with 2 across, a b1 = 1 fill arches over it and stops.
DISCHARGE = TINY + ["silo.outlet_diameter=0.24", "mesh.fine_size=0.04", "time.end=0.6"]


@pytest.fixture(scope="module")
def discharge(tmp_path_factory):
    """The tiny silo's discharge, run once: (case, run directory, summary)."""
    comm = MPI.COMM_WORLD
    outdir = Path(comm.bcast(str(tmp_path_factory.mktemp("discharge")) if comm.rank == 0 else None, root=0))
    case = load_case("silo-quick", DISCHARGE)
    return case, outdir, scenes.run(case, outdir)


def test_tiny_silo_discharges_through_the_outlet(discharge):
    """The gate opens at 0.3 s and the fill flows out for 0.3 s with remeshing and the outlet sink: material
    leaves, remaining + discharged + the material's own volume change = initial (the ledger; remeshing itself
    changes the volume by < 1e-4, measured 2e-6 where the flow at the outlet folds the boundary), and the volume
    change stays below 1 %."""
    case, outdir, summary = discharge
    for name in ("discharge.png", "max_velocity.png", "wall_pressure_discharge.png", "markers.png",
                 "marker_trajectories.png", "velocity_fields.png", "silo_3d.png"):
        assert name in summary["figures"] and (outdir / name).exists(), name
    assert (outdir / "markers.csv").exists()
    # The last field snapshot, read back with every rank's piece joined, is the mesh of the last output time.
    vertices, triangles, _ = silo_report.read_snapshot(silo_report.snapshot_files(outdir)[-1])
    assert len(vertices) == int(silo_report.read_table(outdir / "timeseries.csv")["nodes"][-1])
    assert len(np.unique(np.sort(triangles, axis=1), axis=0)) == len(triangles)
    # b1 = 1 flows as a funnel: the bottom layer stays mostly beside the outlet (measured 0.79), the share left
    # behind shrinks level by level upwards, and the top layer descends whole.
    fractions = summary["stagnant_fraction"]
    assert len(fractions) == case.output.markers
    assert summary["flow_pattern"] == "funnel flow"
    assert fractions[0] > 0.5 and fractions[-1] == 0.0
    assert all(lower >= upper for lower, upper in zip(fractions, fractions[1:])), fractions
    # `dolfinx-pfem report DIR` recomputes the same results from the files alone.
    if MPI.COMM_WORLD.rank == 0:
        written = json.loads((outdir / "summary.json").read_text())
        del written["stagnant_fraction"]
        (outdir / "summary.json").write_text(json.dumps(written))
        (outdir / "case.toml").write_text(case_to_toml(case))        # as `dolfinx-pfem run` writes it
        again = silo_report.rereport(outdir)
        assert again["stagnant_fraction"] == pytest.approx(fractions)
        assert again["bottom_wall_pressure_rise_rel"] == pytest.approx(summary["bottom_wall_pressure_rise_rel"])
    MPI.COMM_WORLD.Barrier()
    ledger = summary["volume_ledger"]
    assert summary["discharged_volume_m3"] > 1e-3
    assert summary["remeshes"] > 10
    assert abs(ledger["remeshing_change_rel"]) < 1e-4
    balance = (ledger["current_m3"] + ledger["removed_through_sinks_m3"] - ledger["changed_by_material_m3"]
               - ledger["changed_by_remeshing_m3"])
    assert balance == pytest.approx(ledger["initial_m3"], rel=1e-12)
    assert abs(summary["volume_change_rel"]) < 0.01
    assert summary["confinement"]["time_s"] == pytest.approx(0.3)
    assert summary["max_penetration_m"] < 4e-4, "1 % of the 4 cm outlet cells (measured 4e-5 m)"


def test_tiny_silo_flow_rate_against_beverloo(tmp_path_factory):
    """The tiny discharge run to 1 s with outputs every 0.05 s (the fit window 0.65-1 s: material reaches the sink
    from ~0.55 s). Its effective Beverloo coefficient C = Q/(√g D^{5/2}) (D = 0.24 m: √g D^{5/2} = 0.088393 m³/s)
    was measured 0.44 here and 0.51 on silo-quick; C 0.35-0.60 gives 0.0309-0.0530 m³/s, which a rate off by a
    factor of 2 either way leaves."""
    comm = MPI.COMM_WORLD
    outdir = Path(comm.bcast(str(tmp_path_factory.mktemp("rate")) if comm.rank == 0 else None, root=0))
    case = load_case("silo-quick", DISCHARGE + ["time.end=1.0", "output.every=0.05", "output.fields=false",
                                                "output.figures=false"])
    summary = scenes.run(case, outdir)
    assert 0.0309 < summary["volume_flow_rate_m3_s"] < 0.0530
    assert summary["mass_flow_rate_kg_s"] == pytest.approx(2300.0 * summary["volume_flow_rate_m3_s"], rel=1e-12)


def test_interrupted_discharge_resumes_to_the_same_results(discharge, shared_tmp, interrupted_run):
    """The tiny discharge checkpointed once at a remesh after 0.32 s, interrupted at 0.47 s and resumed: the rows
    written after the checkpoint (at 0.4 s) are dropped, and the continued run writes the uninterrupted run's
    tables (every digit written) and results (1e-9: the summaries' reductions may differ in the last bit with the
    memory layout), its field index lists one snapshot per output time, and the finished run leaves no checkpoint."""
    from dolfinx_pfem import checkpoint

    reference_case, reference_dir, reference = discharge
    case = load_case("silo-quick", DISCHARGE + ["output.figures=false", "output.checkpoint_minutes=1e-9"])
    interrupted_run(case, shared_tmp, checkpoint_after=0.32, interrupt_after=0.47)
    assert silo_report.read_table(shared_tmp / "timeseries.csv")["time_s"][-1] == pytest.approx(0.4)

    summary = scenes.resume(load_case(shared_tmp / "case.toml"), shared_tmp)
    (resumed_at,) = summary["resumed_from_s"]
    assert 0.32 < resumed_at < 0.35
    times = silo_report.read_table(shared_tmp / "timeseries.csv")["time_s"]
    assert np.all(np.diff(times) > 0), "no row twice"
    # One process is deterministic to the last digit, so everything after the resume must match. Under mpirun,
    # two identical uninterrupted runs of this case already part once the outlet opens (t > 0.5 s): MUMPS's
    # parallel round-off is amplified by the contact stick/slip switches (measured at 0.6 s: 2.6e-3 against
    # 1.4e-3 m³ discharged). There the rows up to the opening must match every digit.
    deterministic = MPI.COMM_WORLD.size == 1
    if MPI.COMM_WORLD.rank == 0:
        reference_rows = (reference_dir / "timeseries.csv").read_text().splitlines()
        rows = (shared_tmp / "timeseries.csv").read_text().splitlines()
        assert len(rows) == len(reference_rows)
        before_opening = 1 + int(np.sum(times <= 0.5 + 1e-9))
        assert rows[:before_opening] == reference_rows[:before_opening]
        if deterministic:
            assert rows == reference_rows
            for table in ("wall_pressure.csv", "markers.csv"):
                assert (shared_tmp / table).read_text() == (reference_dir / table).read_text(), table
        assert len(silo_report.snapshot_files(shared_tmp)) == len(rows) - 1
    if deterministic:
        for key in ("steps", "remeshes", "nodes"):
            assert summary[key] == reference[key], key
        for key in ("discharged_volume_m3", "volume_flow_rate_m3_s", "volume_change_rel", "max_velocity_m_s"):
            assert summary[key] == pytest.approx(reference[key], rel=1e-9, abs=1e-15, nan_ok=True), key
    assert not (shared_tmp / checkpoint.NAME).exists()


@pytest.mark.serial
def test_cli_run_writes_the_run_directory(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "dolfinx_pfem", "run", "silo-quick", "--out", str(out)]
    for item in TINY + ["output.fields=false", "output.figures=false"]:
        args += ["--set", item]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (out / "case.toml").exists() and (out / "summary.json").exists()
    assert "fill_height = 1.0" in (out / "case.toml").read_text()
