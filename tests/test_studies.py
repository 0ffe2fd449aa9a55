"""`dolfinx-pfem study NAME`: the silo parameter studies (paper Figs. 5, 6, 9).

Bad input is refused before anything runs (exit 2): an unknown study, a `--set` of the key the study varies. One
real mini-study — silo-hydrostatic on a tiny silo with two bulk moduli — checks the table, the figure and the
physics: with a smooth wall the elastic fill's wall pressure is K0 ρ g (H − z), K0 = ν/(1 − ν), which tends to
the hydrostatic ρ g (H − z) as κ grows (ν → 1/2): κ = 60 MPa (ν 0.44, K0 0.80) deviates by ~11 % of ρ g H,
κ = 600 MPa (ν 0.494, K0 0.98) by ~2 %. Runs serially and under `mpirun -n 2` (the mini-study is collective).
"""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from dolfinx_pfem import cli, studies
from dolfinx_pfem.errors import ConfigError

# A 1 m × 1 m fill filled over 0.15 s, at rest at 0.3 s (as in test_silo_scene.py). b1 = 1 instead of the study's
# b1 = 0 (a liquid, K = 1 at every κ: checked in test_silo_scene.py): the fill stays elastic behind the smooth wall,
# at rest (kinetic energy 2e-3 J), so its K0 = ν/(1 − ν) shows the approach to hydrostatic as κ grows.
TINY = ["silo.diameter=1.0", "silo.fill_height=1.0", "silo.outlet_diameter=0.2", "silo.outlet_edge_radius=0.01",
        "silo.fill_time=0.15", "silo.outlet_open_time=0.3", "mesh.size=0.1", "mesh.fine_size=0.05",
        "output.every=0.1", "output.fields=false", "material.friction=1.0"]


def _sets(items):
    return [arg for item in items for arg in ("--set", item)]


def test_unknown_study_exits_2_listing_the_studies(capsys, tmp_path):
    status = cli.main(["study", "silo-frictoin", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert status == 2
    assert not (tmp_path / "x").exists()
    if cli._env_rank() == 0:                      # under mpirun the error is printed once, by rank 0
        assert err.startswith("error: study 'silo-frictoin'") and "silo-wall-pressure" in err


def test_unknown_study_message_names_the_valid_ones():
    with pytest.raises(ConfigError) as info:
        studies.get_study("silo-frictoin")
    message = str(info.value)
    assert "did you mean 'silo-friction'" in message
    for name in studies.STUDIES:
        assert name in message


@pytest.mark.parametrize("name", list(studies.STUDIES))
def test_a_set_of_the_varied_key_is_refused(name, tmp_path):
    key = studies.STUDIES[name].key
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        studies.plan(name, overrides=[f" {key} = 0.5"])
    assert cli.main(["study", name, "--out", str(tmp_path / "x"), "--set", f"{key}=0.5"]) == 2
    assert not (tmp_path / "x").exists()


def test_confinement_studies_stop_at_the_opening_and_refuse_time_end():
    study, runs = studies.plan("silo-wall-pressure", overrides=["silo.outlet_open_time=0.4"])
    assert [value for _, value, _ in runs] == list(study.values)
    assert all(case.time.end == 0.4 and case.material.friction == value for _, value, case in runs)
    assert runs[0][2].name == "silo-wall-pressure-b1-0.00"
    with pytest.raises(ConfigError, match=r"time\.end"):
        studies.plan("silo-hydrostatic", overrides=["time.end=2"])


def test_study_settings_then_overrides_then_the_varied_value():
    _, runs = studies.plan("silo-hydrostatic", overrides=["material.friction=0.7", "mesh.size=0.2"],
                           values=[1e7, 1e8])
    assert [case.material.bulk_modulus for _, _, case in runs] == [1e7, 1e8]
    assert all(case.silo.wall_friction == 0.0 for _, _, case in runs)          # the study's fixed setting
    assert all(case.material.friction == 0.7 and case.mesh.size == 0.2 for _, _, case in runs)   # --set wins
    _, runs = studies.plan("silo-outlet")
    assert [label for label, _, _ in runs] == ["R-170mm", "R-240mm", "R-310mm"]
    assert runs[0][2].silo.outlet_diameter == 0.34 and runs[0][2].silo.discharge_volume is not None
    with pytest.raises(ConfigError, match="repeats"):
        studies.plan("silo-outlet", values=[0.34, 0.34])
    with pytest.raises(ConfigError, match="outlet_diameter"):
        studies.plan("silo-outlet", values=[5.0])          # the case's own validation applies to every run
    with pytest.raises(ConfigError, match="not a number"):
        studies.parse_values("0.3,big")


def test_hydrostatic_deviation():
    z = np.linspace(0.0, 2.0, 21)
    rho_g, height = 2e4, 2.0
    exact = rho_g * (height - z)
    assert studies.hydrostatic_deviation(z, exact, rho_g, height) == pytest.approx((0.0, 0.0), abs=1e-15)
    rms, worst = studies.hydrostatic_deviation(z, 0.9 * exact, rho_g, height)
    kept = (z > studies.HYDROSTATIC_BOTTOM_SHARE * height) & (z < studies.HYDROSTATIC_TOP_SHARE * height)
    assert worst == pytest.approx(0.1 * (1 - z[kept][0] / height))     # the lowest node compared: 0.2 m
    assert rms == pytest.approx(np.sqrt(np.mean((0.1 * (1 - z[kept] / height)) ** 2)))


def test_mini_hydrostatic_study(shared_tmp, capsys):
    out = shared_tmp / "study"
    status = cli.main(["study", "silo-hydrostatic", "--case", "silo-quick", "--out", str(out),
                       "--values", "60e6,600e6", *_sets(TINY)])
    assert status == 0
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank != 0:
        return
    for name in ("silo-hydrostatic.csv", "silo-hydrostatic.json", "silo-hydrostatic_wall_pressure.png",
                 "kappa-60MPa/case.toml", "kappa-60MPa/summary.json", "kappa-600MPa/wall_pressure.csv"):
        assert (out / name).exists(), name
    with open(out / "silo-hydrostatic.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r["bulk_modulus_pa"]) for r in rows] == [60e6, 600e6]
    assert all(r["status"].startswith("ok") for r in rows)
    soft, stiff = (float(r["hydrostatic_rms_dev_rel"]) for r in rows)
    assert math.isfinite(soft) and math.isfinite(stiff)
    # K0 = ν/(1 − ν): 0.80 at 60 MPa, 0.98 at 600 MPa (G = 7 MPa). Measured RMS deviation 10.9 % and 1.7 % of
    # ρgH (K 0.82 and 1.00); the bound 5 % leaves room for the corner and the mesh.
    assert stiff < soft
    assert stiff < 0.05
    K = [float(r["lateral_pressure_ratio"]) for r in rows]
    assert K[0] < K[1] and K[1] > 0.9


def test_mini_friction_study_with_a_discharge(shared_tmp):
    """Two b1 on the tiny silo with a 0.3 s discharge: one row per run with the flow rate, the Beverloo band and a
    stagnant fraction per marker level, and the three combined figures."""
    out = shared_tmp / "friction"
    # TINY without its b1 (the study varies it), the discharge set-up of test_silo_scene.py, three marker levels.
    result = studies.run_study("silo-friction", "silo-quick", out, values=[0.85, 1.0], echo=False, overrides=[
        *TINY[:-1], "silo.outlet_diameter=0.24", "mesh.fine_size=0.04", "time.end=0.6", "output.markers=3",
        "output.every=0.05", "output.figures=false"])
    assert result["figures"] == ["silo-friction_markers.png", "silo-friction_stagnant.png",
                                 "silo-friction_flow_rate.png"]
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank != 0:
        return
    for name in result["figures"] + ["silo-friction.csv", "b1-0.85/markers.csv", "b1-1.00/case.toml"]:
        assert (out / name).exists(), name
    with open(out / "silo-friction.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r["b1"]) for r in rows] == [0.85, 1.0]
    for row in rows:
        assert float(row["volume_flow_rate_m3_s"]) > 0 and float(row["discharged_volume_m3"]) > 0
        # Beverloo for the 0.24 m circular outlet, by hand (test_analytic.py): 0.032179-0.057448 m³/s.
        assert (float(row["beverloo_low_m3_s"]), float(row["beverloo_high_m3_s"])) == \
            pytest.approx((0.032179, 0.057448), rel=1e-4)
        run = json.loads((out / f"b1-{float(row['b1']):.2f}" / "summary.json").read_text())   # the table: 6 digits
        assert float(row["volume_flow_rate_m3_s"]) == pytest.approx(run["volume_flow_rate_m3_s"], rel=1e-5)
        assert [float(row[f"stagnant_fraction_L{k}"]) for k in (1, 2, 3)] == \
            pytest.approx(run["stagnant_fraction"], rel=1e-5, abs=1e-6)


def test_discharge_row_from_a_summary():
    """A silo-friction row from a made-up summary: the values are copied, the band split in two columns, the mean
    stagnant fraction of 0.9, 0.3, 0.0 is 0.4, and a level without a fraction (nothing discharged) leaves the mean
    undefined."""
    from dolfinx_pfem.config import load_case

    study = studies.STUDIES["silo-friction"]
    case = load_case("silo-quick", ["output.markers=3"])
    summary = {"volume_flow_rate_m3_s": 0.05, "mass_flow_rate_kg_s": 115.0, "beverloo_band_m3_s": [0.03, 0.06],
               "discharged_volume_m3": 0.02, "max_velocity_m_s": 2.0, "stagnant_fraction": [0.9, 0.3, 0.0],
               "bottom_wall_pressure_rise_rel": 0.5, "confinement": {"lateral_pressure_ratio": 0.8},
               "wall_time_s": 10.0, "steps": 100, "nodes": 500}
    row = studies.headline(study, 1.0, case, summary, Path("."), "ok")
    assert (row["b1"], row["volume_flow_rate_m3_s"], row["mass_flow_rate_kg_s"]) == (1.0, 0.05, 115.0)
    assert (row["beverloo_low_m3_s"], row["beverloo_high_m3_s"]) == (0.03, 0.06)
    assert [row[f"stagnant_fraction_L{k}"] for k in (1, 2, 3)] == [0.9, 0.3, 0.0]
    assert row["mean_stagnant_fraction"] == pytest.approx(0.4, rel=1e-12)
    assert row["lateral_pressure_ratio"] == 0.8 and row["status"] == "ok"
    summary["stagnant_fraction"] = [0.9, float("nan"), 0.0]
    assert math.isnan(studies.headline(study, 1.0, case, summary, Path("."), "ok")["mean_stagnant_fraction"])


def test_mill_speed_study_plan():
    """mill-speed: 35/65/95 % of critical speed on the mill case, one labelled run each; a silo case is refused."""
    study, runs = studies.plan("mill-speed")
    assert [label for label, _, _ in runs] == ["speed-35pct", "speed-65pct", "speed-95pct"]
    assert [case.mill.speed_fraction for _, _, case in runs] == [0.35, 0.65, 0.95]
    assert study.stage == "mill"
    with pytest.raises(ConfigError, match=r"\[mill\] does not belong to scene \"silo\""):
        studies.plan("mill-speed", base="silo-quick")


def test_mill_rods_study_plan():
    """mill-rods: the mill without and with the paper's 15 rods (10 of 15 mm, 5 of 10 mm, steel); other values are
    refused, so is a --set of [mill] rods."""
    _, runs = studies.plan("mill-rods")
    assert [label for label, _, _ in runs] == ["no-rods", "rods"]
    assert runs[0][2].mill.rods == ()
    families = runs[1][2].mill.rods
    assert [(f.diameter, f.count, f.density) for f in families] == [(0.015, 10, 7850.0), (0.010, 5, 7850.0)]
    with pytest.raises(ConfigError, match="mill-rods takes 0"):
        studies.plan("mill-rods", values=[2.0])
    with pytest.raises(ConfigError, match="mill.rods is the key this study varies"):
        studies.plan("mill-rods", overrides=["mill.rods=[]"])


# The tiny mill of test_mill_scene.py (8 mm cells, 0.2 s ramp, 0.3 of a revolution measured).
TINY_MILL = ["mesh.size=0.008", "mesh.fine_size=0.008", "mill.ramp_time=0.2", "mill.revolutions=0.3",
             "output.every=0.01", "time.max_dt=1e-3", "output.fields=false"]


def test_mini_mill_speed_study(shared_tmp):
    """Two speeds of the tiny mill: one row per run, the power figure; the power rises from 35 to 65 % of the
    critical speed (Fig. 17: the torque stays of the same size while ω grows 1.86×)."""
    out = shared_tmp / "mill-speed"
    result = studies.run_study("mill-speed", None, out, values=[0.35, 0.65], echo=False, overrides=TINY_MILL)
    assert result["figures"] == ["mill-speed_power.png", "mill-speed_torque_angle.png"]
    # --reuse reads both runs back (same case.toml) instead of running them again: the same rows.
    again = studies.run_study("mill-speed", None, out, values=[0.35, 0.65], echo=False, overrides=TINY_MILL,
                              reuse=True)
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank != 0:
        return
    with open(out / "mill-speed.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r["speed_fraction"]) for r in rows] == [0.35, 0.65]
    assert all(r["status"] == "ok" for r in rows)
    slow, fast = (float(r["mean_power_w"]) for r in rows)
    assert 0.0 < slow < fast
    for row in rows:
        assert abs(float(row["energy_vs_tractions_rel"])) < 0.05
        assert float(row["wall_time_per_simulated_s"]) > 0.0
    assert [row["wall_time_s"] for row in again["rows"]] == [row["wall_time_s"] for row in result["rows"]]


@pytest.mark.serial
def test_reuse_continues_a_stopped_run_from_its_checkpoint(tmp_path, monkeypatch):
    """With --reuse a run whose directory holds its case.toml and a checkpoint (stopped by a signal, or killed) is
    continued from it, one that holds its summary.json only is read back, and one with neither is run."""
    from dolfinx_pfem import checkpoint, scenes
    from dolfinx_pfem.config import case_to_toml

    _, runs = studies.plan("mill-speed", values=[0.35, 0.65, 0.95])
    out = tmp_path / "study"
    (stopped, _, stopped_case), (finished, _, finished_case), (new, _, _) = runs
    for label, case in ((stopped, stopped_case), (finished, finished_case)):
        (out / label).mkdir(parents=True)
        (out / label / "case.toml").write_text(case_to_toml(case), encoding="utf-8")
        (out / label / "summary.json").write_text('{"stopped_because": "as written"}', encoding="utf-8")
    (out / stopped / checkpoint.NAME).write_bytes(b"")
    calls = []
    monkeypatch.setattr(scenes, "run", lambda case, rundir: calls.append(("run", rundir.name)) or {})
    monkeypatch.setattr(scenes, "resume", lambda case, rundir: calls.append(("resume", rundir.name)) or {})
    from dolfinx_pfem import study_figures

    monkeypatch.setattr(study_figures, "study_figures", lambda study, outdir, results: [])
    result = studies.run_study("mill-speed", None, out, values=[0.35, 0.65, 0.95], echo=False, reuse=True)
    assert calls == [("resume", stopped), ("run", new)]
    assert [row["status"] for row in result["rows"]] == ["ok", "ok: as written", "ok"]


def test_silo_filling_plans_the_gravity_ramp_and_layered_runs():
    _, runs = studies.plan("silo-filling", values=[0, 8])
    (ramp_label, _, ramp), (layers_label, _, layered) = runs
    assert (ramp_label, layers_label) == ("gravity-ramp", "layers-8")
    assert ramp.silo.filling == "gravity_ramp" and ramp.silo.fill_rate is None
    assert (layered.silo.filling, layered.silo.fill_layers, layered.silo.fill_rate) == ("layers", 8, 177.3)
    with pytest.raises(ConfigError, match="layer count"):
        studies.plan("silo-filling", values=[2.5])
