"""`dolfinx-pfem run CASE --error-bar`: the two coarser runs, the bars in summary.json, error_bar.csv and the
figure, bad options and a failing coarse run.

A stand-in scene whose answers are exact power laws of the mesh size checks the whole path against the known
limit; a tiny column collapse checks it on the real scene, serially and under ``mpirun -n 2``.
"""

import csv
import json
import math
import sys
import types
from pathlib import Path

import pytest

import dolfinx_pfem
from dolfinx_pfem import cli
from dolfinx_pfem.errors import SimulationError

COLUMN = ["column.width=0.1", "column.height=0.1", "column.floor_friction=0.5", "mesh.size=0.01",
          "mesh.fine_size=0.01", "time.max_dt=2e-3", "time.end=0.15", "output.every=0.05",
          "output.fields=false", "output.figures=false"]


def _sets(items):
    return [part for item in items for part in ("--set", item)]


@pytest.fixture
def power_law_scene(monkeypatch):
    """A stand-in column scene: runout 0.3 + 2 h and final height 0.05 − 3 h², h = [mesh] fine_size (m)."""
    mod = types.ModuleType("dolfinx_pfem.scenes")
    mod.validate = lambda case: None
    mod.fail_below = math.inf

    def run(case, outdir):
        h = case.mesh.fine_size
        if h > mod.fail_below:
            raise SimulationError(f"element inverted at h = {h:g} m")
        return {"scene": "column", "runout_m": 0.3 + 2.0 * h, "final_height_m": 0.05 - 3.0 * h**2, "figures": []}

    mod.run = run
    monkeypatch.setitem(sys.modules, "dolfinx_pfem.scenes", mod)
    monkeypatch.setattr(dolfinx_pfem, "scenes", mod, raising=False)
    return mod


@pytest.mark.serial
def test_power_law_answers_get_their_exact_limits(tmp_path, power_law_scene, capsys):
    out = tmp_path / "run"
    assert cli.main(["run", "column", "--out", str(out), "--error-bar", "--refinement-ratio", "1.5",
                     "--set", "mesh.size=0.01", "--set", "mesh.fine_size=0.01"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    runout = summary["error_bar"]["headlines"]["runout_m"]
    assert runout["sizes_m"] == pytest.approx([0.01, 0.015, 0.0225])
    assert runout["observed_order"] == pytest.approx(1.0, rel=1e-9) and runout["asymptotic"]
    assert runout["extrapolated"] == pytest.approx(0.3, abs=1e-12)
    assert runout["error_bar"] == pytest.approx(1.25 * 2.0 * 0.01, rel=1e-9)   # F_s times the true error
    height = summary["error_bar"]["headlines"]["final_height_m"]
    # Order 2 against the formal order 1: bounded to p = 1 with F_s = 3, an over-estimate of the true 3e-4 error.
    assert height["observed_order"] == pytest.approx(2.0, rel=1e-9) and height["safety_factor"] == 3.0
    assert height["error_bar"] > 3.0 * 3e-4
    assert all((out / "error-bar" / f"coarse-{k}" / "case.toml").is_file() for k in (1, 2))
    assert (out / "error_bar.png").is_file()
    with (out / "error_bar.csv").open() as handle:
        rows = {row["headline"]: row for row in csv.DictReader(handle)}
    assert float(rows["runout_m"]["extrapolated"]) == pytest.approx(0.3, abs=1e-9)
    assert "runout_m = 0.32 ± 0.025 m" in capsys.readouterr().out


@pytest.mark.serial
def test_a_failing_coarse_run_keeps_the_fine_run_and_exits_1(tmp_path, power_law_scene, capsys):
    power_law_scene.fail_below = 0.015   # coarse-2 (h = 0.02) fails
    out = tmp_path / "run"
    assert cli.main(["run", "column", "--out", str(out), "--error-bar", "--set", "mesh.size=0.01",
                     "--set", "mesh.fine_size=0.01"]) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert "coarse-2" in summary["error_bar"]["status"] and "element inverted" in summary["error_bar"]["status"]
    assert summary["runout_m"] == pytest.approx(0.32)
    assert "coarse-2" in capsys.readouterr().err


@pytest.mark.serial
@pytest.mark.parametrize("arguments, named", [(["--error-bar", "--refinement-ratio", "1.05"], "--refinement-ratio 1.05"),
                                              (["--refinement-ratio", "1.5"], "without --error-bar")])
def test_bad_refinement_ratio_exits_2_naming_it(tmp_path, power_law_scene, capsys, arguments, named):
    out = tmp_path / "run"
    assert cli.main(["run", "column", "--out", str(out), *arguments]) == 2
    assert named in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.serial
def test_a_coarse_mesh_the_scene_refuses_exits_2_before_any_run(tmp_path, capsys):
    out = tmp_path / "run"
    items = [item.replace("0.01", "0.0125") if item.startswith("mesh.") else item for item in COLUMN]
    assert cli.main(["run", "column", "--out", str(out), "--error-bar", *_sets(items)]) == 2
    assert "--error-bar: the coarse-2 run's mesh (mesh.size=0.025" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.mpi
def test_tiny_column_error_bar_reads_each_run(shared_tmp, comm):
    """The bar's values are the three runs' own runouts, the fine run is the plain run, and the coarse meshes are
    √2 and 2 times the case's."""
    out = shared_tmp / "column"
    assert cli.main(["run", "column", "--out", str(out), "--error-bar", *_sets(COLUMN)]) == 0
    plain = shared_tmp / "plain"
    assert cli.main(["run", "column", "--out", str(plain), *_sets(COLUMN)]) == 0
    comm.Barrier()
    summary = json.loads((out / "summary.json").read_text())
    bar = summary["error_bar"]["headlines"]["runout_m"]
    runs = [out, out / "error-bar" / "coarse-1", out / "error-bar" / "coarse-2"]
    own = [json.loads((Path(run) / "summary.json").read_text())["runout_m"] for run in runs]
    assert bar["values"] == own
    assert own[0] == pytest.approx(json.loads((plain / "summary.json").read_text())["runout_m"], rel=1e-9)
    sizes = [float(next(line.split("=")[1] for line in (Path(run) / "case.toml").read_text().splitlines()
                        if line.startswith("fine_size"))) for run in runs]
    assert sizes == pytest.approx([0.01, 0.01 * math.sqrt(2.0), 0.02])
    assert not (out / "error_bar.png").exists()      # output.figures = false
