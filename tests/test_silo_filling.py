"""Filling the silo in flat layers (`[silo] filling = "layers"`, `scenes.silo.filling`, `PfemDomain.add_layer`): the
schedule, bad input, and a tiny silo of liquid filled in three layers, which must end hydrostatic with its
volume booked exactly and one marker line per layer."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem import scenes
from dolfinx_pfem.config import load_case
from dolfinx_pfem.errors import ConfigError
from dolfinx_pfem.scenes.silo import report as silo_report
from dolfinx_pfem.scenes.silo.filling import Filling

# D 1 m, fill 1 m in three layers 0.05 s apart (π/4 · 1/3 m³ each at 5.236 m³/s), 0.15 s to settle.
LAYER_RATE = math.pi * 0.25 / 3 / 0.05
LAYERED = ["silo.diameter=1.0", "silo.fill_height=1.0", "silo.outlet_diameter=0.2", "silo.outlet_edge_radius=0.01",
           'silo.filling="layers"', "silo.fill_layers=3", f"silo.fill_rate={LAYER_RATE!r}",
           "silo.outlet_open_time=0.15", "mesh.size=0.1", "mesh.fine_size=0.05", "time.end=0.3",
           "output.every=0.05", "output.fields=false", "output.figures=false"]


def test_layer_schedule():
    filling = Filling.of(load_case("silo-quick", LAYERED))
    assert filling.layer_interval == pytest.approx(0.05, rel=1e-12)
    assert [name for name, _ in filling.layer_placements()] == ["layer 1", "layer 2"]
    assert [t for _, t in filling.layer_placements()] == pytest.approx([0.05, 0.10], rel=1e-12)
    assert filling.filling_end == pytest.approx(0.15, rel=1e-12)
    assert filling.opening_time == pytest.approx(0.30, rel=1e-12)
    assert [filling.layer_top(k) for k in range(3)] == pytest.approx([1 / 3, 2 / 3, 1.0])
    assert filling.gravity_at(0.0) == 9.81
    ramp = Filling.of(load_case("silo-quick", ["silo.fill_time=0.2"]))
    assert ramp.layers == 1 and ramp.layer_placements() == [] and ramp.gravity_at(0.05) == pytest.approx(9.81 / 4)
    # Plane strain: the fill rate is per metre of slot length of the whole slot silo, width D.
    slot = Filling.of(load_case("silo-quick", LAYERED + ["case.model=plane_strain"]))
    assert slot.layer_interval == pytest.approx(1.0 / 3 / LAYER_RATE, rel=1e-12)


@pytest.mark.parametrize("setting, key", [("silo.fill_rate=0.0", "fill_rate"), ("silo.fill_layers=0", "fill_layers"),
                                          ("silo.fill_time=0.1", "fill_time")])
def test_bad_layer_input_names_the_key(setting, key):
    with pytest.raises(ConfigError, match=rf"\[silo\] {key}"):
        load_case("silo-quick", LAYERED + [setting])


def test_layers_need_a_fill_rate():
    with pytest.raises(ConfigError, match=r"\[silo\] fill_rate: required"):
        load_case("silo-quick", ['silo.filling="layers"'])


@pytest.fixture(scope="module")
def layered_liquid(tmp_path_factory):
    """b1 = 0, b2 = 0 against a smooth wall, filled in three layers: a liquid at rest when the gate opens."""
    out = tmp_path_factory.mktemp("layered") if MPI.COMM_WORLD.rank == 0 else None
    out = MPI.COMM_WORLD.bcast(out, root=0)
    case = load_case("silo-quick", LAYERED + ["material.friction=0.0", "silo.wall_friction=0.0"])
    return case, out, scenes.run(case, out)


def test_layered_liquid_is_hydrostatic(layered_liquid):
    """The hydrostatic limit holds with layered filling: wall pressure ρ g (H − z) to 1 % of ρ g H, K = 1, the
    floor carries the weight."""
    confinement = layered_liquid[2]["confinement"]
    assert confinement["bottom_force_over_weight"] == pytest.approx(1.0, abs=2e-3)
    assert confinement["lateral_pressure_ratio"] == pytest.approx(1.0, abs=0.01)
    assert confinement["wall_pressure_rms_dev_rel"] < 0.01
    assert confinement["max_velocity_m_s"] < 0.02, "at rest"


def test_layered_fill_books_the_volume_it_placed(layered_liquid):
    """Three layers make the whole fill: what the ledger books as placed (initial + inflow) is the silo's
    π R² H up to the few-millimetre settlement each layer is placed onto, and the material's own change is its
    elastic compaction, ρ g H/(2 κ) ≈ 2e-4 of the volume: an inflow booked wrong would land there."""
    ledger = layered_liquid[2]["volume_ledger"]
    placed = ledger["initial_m3"] + ledger["added_by_filling_m3"]
    assert ledger["added_by_filling_m3"] > 0.6 * placed
    assert placed == pytest.approx(math.pi * 0.25 * 1.0, rel=5e-3)
    assert abs(ledger["changed_by_material_m3"]) < 5e-4 * placed
    assert ledger["current_m3"] == pytest.approx(placed + ledger["changed_by_material_m3"]
                                                 + ledger["changed_by_remeshing_m3"], rel=1e-12)


def test_each_layer_has_its_marker_line(layered_liquid):
    """Line k is seeded at layer k's mid-height when the layer is placed, absent (NaN) before, and every one of
    its markers is found in the material (the outermost at the layer's wall side)."""
    case, out, _ = layered_liquid
    if MPI.COMM_WORLD.rank != 0:
        return
    times, _, positions = silo_report.read_markers(out / "markers.csv")
    assert positions.shape[1] == 3
    for level, placed in enumerate([0.0, 0.05, 0.10]):
        before = times < placed - 1e-9
        assert np.isnan(positions[before, level]).all()
        heights = positions[-1, level, :, 1]
        np.testing.assert_allclose(heights, (level + 0.5) / 3, atol=5e-3)
        assert np.isfinite(positions[times > placed + 1e-9, level]).all()   # a row at the placement precedes it
        assert positions[-1, level, -1, 0] == pytest.approx(0.5, abs=1e-6)


@pytest.mark.serial
def test_interrupted_layered_fill_resumes_to_the_same_results(layered_liquid, shared_tmp, interrupted_run):
    """Checkpointed at a remesh after the second layer is placed (0.05 s) and interrupted before the third
    (0.09 s), the resumed run places the rest, books the same inflow and writes the uninterrupted run's tables
    to the last digit (one process is deterministic)."""
    reference_case, reference_dir, reference = layered_liquid
    case = load_case("silo-quick", LAYERED + ["material.friction=0.0", "silo.wall_friction=0.0",
                                              "output.checkpoint_minutes=1e-9"])
    interrupted_run(case, shared_tmp, checkpoint_after=0.055, interrupt_after=0.09)
    summary = scenes.resume(load_case(shared_tmp / "case.toml"), shared_tmp)
    (resumed_at,) = summary["resumed_from_s"]
    assert 0.055 < resumed_at < 0.09
    for table in ("timeseries.csv", "wall_pressure.csv", "markers.csv"):
        assert (shared_tmp / table).read_text() == (reference_dir / table).read_text(), table
    assert summary["volume_ledger"]["added_by_filling_m3"] == \
        pytest.approx(reference["volume_ledger"]["added_by_filling_m3"], rel=1e-12)


def test_every_marker_of_a_frictional_layered_fill_stays_in_the_material(shared_tmp):
    """The pellets on a rough wall in four layers: a layer's wall side stands where the surface met the wall, a
    hair inside it, so a marker seeded at the wall itself lay outside the material and was lost (one NaN marker on
    the last line before the lines ended inside the outermost surface node)."""
    case = load_case("silo-quick", LAYERED + ["silo.fill_layers=4", f"silo.fill_rate={4 / 3 * LAYER_RATE!r}"])
    scenes.run(case, shared_tmp)
    if MPI.COMM_WORLD.rank == 0:
        _, _, positions = silo_report.read_markers(shared_tmp / "markers.csv")
        assert np.isfinite(positions[-1]).all()
        np.testing.assert_allclose(positions[-1, :, -1, 0], 0.5, atol=1e-3)
