"""The mill scene: the charge's outline, the steady-revolution analysis, and a tiny mill end to end.

The end-to-end run turns a coarse charge (8 mm elements, ~500 nodes) at 35 % of critical speed for 0.3 of a
revolution after a 0.2 s ramp; the three torque estimates (contact tractions, energy balance, lever arm of the
weight) must agree and the charge must keep its volume. Runs serially and under `mpirun -n 2`.
"""

import json
import math

import numpy as np
import pytest

from dolfinx_pfem import scenes
from dolfinx_pfem.config import load_case
from dolfinx_pfem.errors import ConfigError
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.scenes.mill import driver as mill, report as mill_report
from dolfinx_pfem.time_control import step_towards
from dolfinx_pfem.tools import Drum

RADIUS, LIFTERS, LIFTER_DIAMETER = 0.142, 8, 0.025


@pytest.mark.serial
@pytest.mark.parametrize("filling", [0.2, 0.35, 0.5])
def test_charge_outline_fills_the_drum_to_the_filling(filling):
    """The outline's area is filling·πR² (to 0.2 %: chords of 3.6 mm on the shell and the lifters' arcs), its
    vertices lie in the drum's free region, and its level side is flat."""
    outline, markers, level = initial.mill_charge_outline(RADIUS, filling, LIFTERS, LIFTER_DIAMETER, 0.0036,
                                                          phase=mill.LIFTER_PHASE)
    x, y = outline.T
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area == pytest.approx(filling * math.pi * RADIUS ** 2, rel=2e-3)
    drum = Drum(RADIUS, LIFTERS, LIFTER_DIAMETER, phase=mill.LIFTER_PHASE)
    assert drum.distance(outline).min() > -1e-9
    assert np.all(y <= level + 1e-12)
    assert np.all(markers == initial.FREE_SURFACE), "one marker: no corners the remesher must keep"
    assert y[0] == pytest.approx(level) and y[-1] == pytest.approx(level)


@pytest.mark.serial
def test_filleted_drum_is_an_exact_distance():
    """With 3 mm fillets the drum's distance equals the sharp one within 3 mm of the surface away from the
    lifter–shell junctions, is smaller near them (the fillet is solid), and its normal is its gradient."""
    sharp = Drum(RADIUS, LIFTERS, LIFTER_DIAMETER)
    rounded = Drum(RADIUS, LIFTERS, LIFTER_DIAMETER, fillet=0.003)
    points = np.random.default_rng(1).uniform(-0.15, 0.15, (50000, 2))
    d_sharp, d_round = sharp.distance(points), rounded.distance(points)
    offset = 2.0 * math.asin(0.5 * LIFTER_DIAMETER / (2.0 * RADIUS))
    junctions = np.array([[RADIUS * math.cos(2 * math.pi * k / 8 + s * offset),
                           RADIUS * math.sin(2 * math.pi * k / 8 + s * offset)] for k in range(8) for s in (1, -1)])
    to_junction = np.min(np.hypot(points[:, None, 0] - junctions[None, :, 0],
                                  points[:, None, 1] - junctions[None, :, 1]), axis=1)
    far = (to_junction > 0.012) & (np.abs(d_sharp) < 0.003)
    assert np.abs(d_sharp - d_round)[far].max() < 1e-12
    near = to_junction < 0.003
    assert np.all(d_round[near] <= d_sharp[near] + 1e-12) and (d_sharp - d_round)[near].max() > 5e-4
    h = 1e-7
    gradient = np.stack([(rounded.distance(points + [h, 0]) - rounded.distance(points - [h, 0])) / (2 * h),
                         (rounded.distance(points + [0, h]) - rounded.distance(points - [0, h])) / (2 * h)], axis=1)
    assert np.abs(gradient - rounded.normal(points)).max() < 1e-5


@pytest.mark.serial
def test_dominant_period_of_a_sampled_oscillation():
    """A 0.125 s sine on a trend, sampled every 5 ms over one second, gives its period within 1 %."""
    t = np.arange(0.0, 1.0 + 1e-12, 0.005)
    signal = 3.0 + 0.5 * t + 0.8 * np.sin(2 * np.pi * t / 0.125 + 0.3) + 0.2 * np.sin(2 * np.pi * t / 0.05)
    assert mill_report.dominant_period(t, signal) == pytest.approx(0.125, rel=0.01)
    # The weaker 0.05 s oscillation is found in its band (±25 %), at 0.2/0.8 of the dominant's amplitude.
    period, share = mill_report.band_period(t, signal, 0.055)
    assert period == pytest.approx(0.05, rel=0.01) and share == pytest.approx(0.25, rel=0.15)


@pytest.mark.serial
def test_steady_revolution_means_and_repose_estimate():
    """Means over the measured window only; torque-arm estimate M g d_c sin θ_r and its power at ω."""
    plan = {"measured_from_s": 1.0, "period_s": 1.0, "omega_rad_s": 2 * math.pi}
    history = [{"time_s": t, "torque_tractions_nm": 10.0 if t >= 1.0 else 99.0, "torque_energy_nm": 9.6,
                "torque_lever_arm_nm": 10.5, "drum_speed_rad_s": 2 * math.pi, "repose_angle_deg": 30.0}
               for t in np.linspace(0.0, 2.0, 201)]
    out = mill_report.steady_revolution(history, plan, lifters=8, mass=2.0, gravity=10.0, rest_centroid_distance=0.1)
    assert out["mean_torque_nm"] == pytest.approx(10.0)
    assert out["mean_power_w"] == pytest.approx(20 * math.pi)
    assert out["energy_vs_tractions_rel"] == pytest.approx(-0.04)
    assert out["lever_arm_vs_tractions_rel"] == pytest.approx(0.05)
    assert out["torque_repose_nm"] == pytest.approx(2.0 * 10.0 * 0.1 * 0.5)
    assert out["lifter_period_s"] == pytest.approx(0.125)
    assert out["measured_revolutions"] == pytest.approx(1.0)


@pytest.mark.serial
def test_interval_mean_is_the_time_average_of_the_steps():
    """The output row's torque is the per-step values weighted by the steps' lengths; each output starts anew."""
    interval = mill.IntervalMean()
    interval.add({"torque_tractions_nm": 1.0, "drum_power_w": 2.0}, 1e-3)
    interval.add({"torque_tractions_nm": 4.0, "drum_power_w": 2.0}, 3e-3)
    means = interval.means()
    assert means["torque_tractions_nm"] == pytest.approx(3.25) and means["drum_power_w"] == pytest.approx(2.0)
    interval.add({"torque_tractions_nm": -1.0, "drum_power_w": 0.0}, 5e-4)
    assert interval.means() == {"torque_tractions_nm": pytest.approx(-1.0), "drum_power_w": 0.0}
    # The energy-balance torque is the interval's work per radian: 3 J over 0.5 rad, not the mean of P/ω (which
    # the first step, at ω = 0.01 rad/s, would take to 50 N·m).
    interval.add({"energy_balance_power_w": 1.0, "drum_speed_rad_s": 0.01}, 0.5)
    interval.add({"energy_balance_power_w": 5.0, "drum_speed_rad_s": 0.99}, 0.5)
    assert mill.energy_torque(interval.means()) == {"torque_energy_nm": pytest.approx(6.0)}
    assert math.isnan(mill.energy_torque({"energy_balance_power_w": 1.0, "drum_speed_rad_s": 0.0})["torque_energy_nm"])


@pytest.mark.serial
def test_step_towards_never_leaves_a_sliver():
    assert step_towards(1e-3, 0.0, 0.01, 1e-6) == 1e-3
    assert step_towards(1e-3, 0.0, 1.5e-3, 1e-6) == pytest.approx(0.75e-3)
    assert step_towards(1e-3, 0.0, 0.8e-3, 1e-6) == pytest.approx(0.8e-3)
    t, steps = 0.0, []
    while t < 0.0105 - 1e-12:
        steps.append(step_towards(1e-3, t, 0.0105, 1e-6))
        t += steps[-1]
    assert t == pytest.approx(0.0105) and min(steps) >= 0.5e-3


@pytest.mark.serial
@pytest.mark.parametrize("override, words", [
    (["case.model=axisymmetric"], ["[case] model", "plane strain"]),
    (["solver.scheme=implicit", "mill.rods=[{diameter = 0.015, count = 2, density = 7850.0}]"],
     ["[solver] scheme", "Impl-Ex"]),
    (["mill.rods=[{diameter = 0.04, count = 12, density = 7850.0}]"], ["[mill] rods", "do not fit"]),
    (["mill.step_angle=1e-9"], ["[mill] step_angle = 1e-09", "min_dt"]),
])
def test_mill_refuses_what_it_cannot_model(override, words):
    case = load_case("mill", override)
    with pytest.raises(ConfigError) as error:
        scenes.validate(case)
    for word in words:
        assert word in str(error.value)


@pytest.mark.serial
def test_step_angle_bounds_the_step_by_the_drum_rotation():
    """Δt ≤ step_angle/ω at the target speed and ≤ [time] max_dt, whichever is smaller."""
    for fraction, angle, expected in ((0.95, 3e-3, None), (0.35, 3e-3, 1e-3), (0.95, 1.0, 1e-3)):
        case = load_case("mill", [f"mill.speed_fraction={fraction}", "time.max_dt=1e-3",
                                  f"mill.step_angle={angle}"])
        plan = mill.schedule(case)
        if expected is None:
            expected = angle / (fraction * math.sqrt(case.gravity / (0.5 * case.mill.diameter)))
            assert expected < 1e-3
        assert mill.largest_step(case, plan) == pytest.approx(expected, rel=1e-12)


# Δt up to 1 ms (a step angle of 1 rad never binds): the numbers below were measured so.
TINY = ["mesh.size=0.008", "mesh.fine_size=0.008", "mill.ramp_time=0.2", "mill.revolutions=0.3",
        "mill.speed_fraction=0.35", "output.every=0.01", "time.max_dt=1e-3", "mill.step_angle=1.0"]


@pytest.mark.mpi
def test_tiny_mill_torques_agree(shared_tmp):
    case = load_case("mill", TINY)
    summary = scenes.run(case, shared_tmp)
    for name in ("summary.json", "timeseries.csv", "fields.pvd", "torque_time.png", "torque_angle.png",
                 "mill_fields.png"):
        assert (shared_tmp / name).exists(), name
    written = json.loads((shared_tmp / "summary.json").read_text())
    assert written["steps"] == summary["steps"] > 0
    plan = mill.schedule(case)
    assert summary["time_s"] == pytest.approx(plan["end_s"])
    assert summary["charge_mass_kg"] == pytest.approx(1675.0 * 0.35 * math.pi * RADIUS ** 2 * 0.441, rel=0.01)
    # The drum lifts the charge on its rising (+x) side: a positive driving torque and power.
    assert summary["mean_torque_nm"] > 1.0 and summary["mean_power_w"] > 0.0
    # Power against an independent estimate: the charge's weight m g acting at its rest centroid distance turned
    # by the measured repose angle, times ω (measured 20.95 W against 22.5 W).
    assert summary["mean_power_w"] == pytest.approx(summary["power_repose_w"], rel=0.15)
    # Measured serially: energy −1.2 %, lever arm within 10 % (0.3 of a revolution after the ramp is not yet
    # steady), the material's volume within 1e-3, repose 39°, deepest penetration below 4 mm. Whether a cascade
    # closes a gap by merging depends on where it lands; when it does, the compaction is the merged volume
    # (tests/test_remesh.py checks the merge volumes against exact ones).
    assert abs(summary["energy_vs_tractions_rel"]) < 0.03
    assert abs(summary["lever_arm_vs_tractions_rel"]) < 0.1
    assert abs(summary["volume_change_rel"]) < 1e-3
    assert abs(summary["volume_drift_rel"]) < 1e-3
    assert summary["volume_compacted_rel"] == pytest.approx(summary["volume_merged_rel"], rel=1e-3, abs=1e-12)
    assert 20.0 < summary["repose_angle_deg"] < 60.0
    assert summary["max_penetration_m"] < 0.004


ROD_FAMILIES = "[{diameter = 0.02, count = 2, density = 7850.0}, {diameter = 0.016, count = 1, density = 7850.0}]"


@pytest.mark.mpi
def test_tiny_mill_with_rods(shared_tmp):
    """The tiny mill with three steel rods (20 and 16 mm: wide enough for its 8 mm cells), solved with the step at
    Δt = 1 ms. The rods ride up with the charge (their centroid moves to x > 0) and stay in the drum (deepest
    penetration < 10 % of a radius, no overlap); the three torques still agree (the lever arm includes the rods'
    weight); the rods' table has a row per rod and output time."""
    case = load_case("mill", [*TINY, f"mill.rods={ROD_FAMILIES}", "output.fields=false"])
    summary = scenes.run(case, shared_tmp)
    assert summary["rods"] == 3
    assert summary["rods_mass_kg"] == pytest.approx(7850.0 * math.pi * (2 * 0.01**2 + 0.008**2) * 0.441, rel=1e-9)
    assert summary["rods_wall_penetration_rel"] < 0.1 and summary["rods_overlap_m"] < 1e-6
    assert abs(summary["energy_vs_tractions_rel"]) < 0.03
    assert abs(summary["lever_arm_vs_tractions_rel"]) < 0.1
    assert abs(summary["volume_change_rel"]) < 0.01
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank == 0:
        table = np.genfromtxt(shared_tmp / "rods.csv", delimiter=",", names=True)
        assert table.size == 3 * len(np.unique(table["time_s"]))
        last = table[table["time_s"] == table["time_s"].max()]
        assert last["x_m"].mean() > 0.0


@pytest.mark.serial
def test_interrupted_mill_with_rods_resumes_to_the_same_results(resumed_against_reference):
    """The tiny mill with its three rods over a 0.1 s ramp and 0.05 of a revolution (to 0.208 s), checkpointed once
    at a remesh after 0.05 s, interrupted at 0.13 s (past the end of the ramp) and resumed: its summary, torque
    table and rods' table are the uninterrupted run's to the last digit (one process is deterministic), so the
    open output interval's sums, the rods' motion and deepest penetration, the passed events and the snapshots of
    the figures came back from the checkpoint; the finished run leaves no checkpoint."""
    overrides = [*TINY, f"mill.rods={ROD_FAMILIES}", "mill.ramp_time=0.1", "mill.revolutions=0.05",
                 "output.fields=false"]
    reference, summary, resumed_at, differences = resumed_against_reference(
        "mill", overrides, checkpoint_after=0.05, interrupt_after=0.13)
    assert summary["resumed_from_s"] == [resumed_at] and 0.05 < resumed_at < 0.1
    assert summary["steps"] == reference["steps"] and len(summary["figures"]) == 3
    assert differences == []


@pytest.mark.serial
def test_a_stop_signal_leaves_the_mill_resumable(tmp_path, monkeypatch):
    """SIGTERM once the short tiny mill is past 0.05 s: Interrupted (signal 15) after its summary so far, marked
    stopped_because "signal SIGTERM …", with the figures its rows allow (not the measured revolution's torque
    against the angle: it starts at the end of the ramp, 0.1 s) and a checkpoint; resumed, it reaches its end (no
    stopped_because) from the checkpoint's time with all three."""
    import os
    import signal

    from dolfinx_pfem import checkpoint, progress
    from dolfinx_pfem.errors import Interrupted

    case = load_case("mill", [*TINY, "mill.ramp_time=0.1", "mill.revolutions=0.05", "output.fields=false"])
    update = progress.Progress.update

    def signal_once(self, t, dt, nodes, value):
        if t > 0.05 and not getattr(self, "signalled", False):
            self.signalled = True
            os.kill(os.getpid(), signal.SIGTERM)
        update(self, t, dt, nodes, value)

    with monkeypatch.context() as patch:
        patch.setattr(progress.Progress, "update", signal_once)
        with pytest.raises(Interrupted) as stop:
            scenes.run(case, tmp_path)
    assert stop.value.signal == signal.SIGTERM and f"dolfinx-pfem resume {tmp_path}" in str(stop.value)
    stopped = json.loads((tmp_path / "summary.json").read_text())
    assert stopped["stopped_because"] == str(stop.value) and 0.05 < stopped["time_s"] < 0.1
    assert stopped["figures"] == ["torque_time.png", "mill_fields.png"] and (tmp_path / checkpoint.NAME).is_file()
    summary = scenes.resume(case, tmp_path)
    assert "stopped_because" not in summary and summary["resumed_from_s"] == [stopped["time_s"]]
    assert summary["figures"] == ["torque_time.png", "torque_angle.png", "mill_fields.png"]
    assert summary["time_s"] == pytest.approx(mill.schedule(case)["end_s"])
