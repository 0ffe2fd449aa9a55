"""Discharge results from a run's files: the stagnant fraction, snapshot choice and the bottom pressure rise,
checked on constructed marker layers and wall-pressure tables with known answers."""

import numpy as np
import pytest

from dolfinx_pfem.scenes.silo import report as silo_report

R = 2.0
AREA = np.pi * R**2


def layers(levels=3, per_level=41):
    r = np.linspace(0.0, R, per_level)
    return np.stack([np.stack([r, np.full_like(r, 1.0 + k)], axis=1) for k in range(levels)])


def test_marker_weights_are_the_ring_areas():
    r = np.linspace(0.0, R, 401)
    weights = silo_report.marker_weights(r, axisymmetric=True)
    assert weights.sum() == pytest.approx(1.0)
    # Share of the disc inside r < R/2 is 1/4 (ring areas), to the trapezoid rule's O(dr) at the cut.
    assert weights[r < 0.5 * R].sum() == pytest.approx(0.25, abs=2e-3)
    assert silo_report.marker_weights(r, axisymmetric=False)[r < 0.5 * R].sum() == pytest.approx(0.5, abs=3e-3)


def test_marker_areas_partition_the_cross_section():
    """Five markers 0.5 m apart on a 2 m radius: each stands for the annulus between the midpoints to its
    neighbours, 2π ∫ r dr = π (b² − a²): the axis marker the disc of radius w₀ = 0.25 m (2π · ½ w₀² = π w₀²),
    the wall marker the annulus 1.75-2 m; together π R² = 4π m²."""
    r = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    assert silo_report.marker_weights(r, axisymmetric=True) == pytest.approx([1 / 64, 1 / 8, 1 / 4, 3 / 8, 15 / 64],
                                                                             rel=1e-14)
    areas = silo_report.marker_areas(r, axisymmetric=True)
    assert areas == pytest.approx(np.pi * np.array([0.0625, 0.5, 1.0, 1.5, 0.9375]), rel=1e-14)
    assert areas.sum() == pytest.approx(4.0 * np.pi, rel=1e-14)
    # Uneven spacing: the annuli still tile the disc, and the axis marker still stands for the disc r < w₀.
    r = np.array([0.0, 0.2, 1.2, 2.0])
    areas = silo_report.marker_areas(r, axisymmetric=True)
    assert areas == pytest.approx(np.pi * np.array([0.01, 0.48, 2.07, 1.44]), rel=1e-14)
    # Plane strain: widths per metre of depth, the axis marker 0.1 m, together the half-width 2 m.
    assert silo_report.marker_areas(r, axisymmetric=False) == pytest.approx([0.1, 0.6, 0.9, 0.4], rel=1e-14)


def test_stagnant_fraction_is_the_area_outside_the_moving_core():
    """41 markers 0.05 m apart; those with r ≤ 0.95 m fall, the rest stay: the stagnant area is the annulus
    outside the midpoint 0.975 m, 1 − 0.975²/2² of the disc (0.76234375), and 1 − 0.975/2 of the width in
    plane strain (0.5125)."""
    initial = layers(levels=1)
    final = initial.copy()
    final[0, :20, 1] -= 1.0
    assert silo_report.stagnant_fraction(initial, final, 1.0, AREA, True) == pytest.approx([0.76234375], rel=1e-12)
    assert silo_report.stagnant_fraction(initial, final, 1.0, 2 * R, False) == pytest.approx([0.5125], rel=1e-12)


def test_whole_silo_cross_section():
    """π R² for the cylinder; the full width 2R per metre of slot length for the plane slot silo."""
    assert silo_report.cross_section(2.0, axisymmetric=True) == pytest.approx(4.0 * np.pi)
    assert silo_report.cross_section(2.0, axisymmetric=False) == 4.0


def test_plug_flow_has_no_stagnant_marker():
    initial = layers()
    discharged = 1.0
    final = initial - [0.0, discharged / AREA]          # every marker falls by the plug-flow descent
    assert silo_report.stagnant_fraction(initial, final, discharged, AREA, True) == [0.0, 0.0, 0.0]


def test_funnel_flow_counts_the_area_that_stays():
    initial = layers()
    final = initial.copy()
    inner = initial[..., 0] < 0.5 * R                   # the core r < R/2 falls, the annulus stays put
    final[inner, 1] -= 1.0
    final[0, :3] = np.nan                               # markers that left through the outlet moved
    fractions = silo_report.stagnant_fraction(initial, final, 1.0, AREA, True)
    assert fractions == pytest.approx([0.75] * 3, abs=0.02)
    assert silo_report.flow_pattern(fractions) == "funnel flow"
    assert silo_report.flow_pattern([0.0, 0.01]) == "mass flow"
    assert all(np.isnan(silo_report.stagnant_fraction(initial, final, 0.0, AREA, True)))


def test_snapshots_are_the_papers_shares_of_the_discharge():
    volumes = np.concatenate([[0.0, 0.0], np.linspace(0.0, 20.0, 201)])
    chosen = silo_report.snapshot_indices(volumes, opening_index=2)
    assert [volumes[row] for _, row in chosen] == pytest.approx([1, 5, 10, 15, 17, 20])


def test_bottom_pressure_rise_compares_the_opening_with_the_discharge():
    heights = np.linspace(0.0, 6.0, 61)
    rows = {"time_s": [], "height_m": [], "material_pressure_pa": []}
    for time, scale in ((0.5, 1.0), (1.0, 1.5), (2.0, 1.2)):
        rows["time_s"] += [time] * heights.size
        rows["height_m"] += list(heights)
        rows["material_pressure_pa"] += list(scale * 1e4 * (6.0 - heights))
    table = {k: np.array(v) for k, v in rows.items()}
    rise = silo_report.bottom_pressure_rise(table, opening_time=0.5, fill_height=6.0)
    assert rise["bottom_wall_pressure_rise_rel"] == pytest.approx(0.5)
    assert rise["bottom_wall_material_pressure_max_time_s"] == 1.0


@pytest.mark.serial        # under mpirun only rank 0 prints the error
def test_report_refuses_a_directory_that_is_not_a_run(tmp_path, capsys):
    from dolfinx_pfem import cli

    assert cli.main(["report", str(tmp_path)]) == 2
    assert "no case.toml" in capsys.readouterr().err
