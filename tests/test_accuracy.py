"""The accuracy studies (`dolfinx-pfem study accuracy-*`): their runs over the knobs, the Richardson reference,
the Pareto front and the options they refuse. The studies themselves run in minutes to an hour: docs/accuracy.md
gives their commands and results."""

import pytest

from dolfinx_pfem import accuracy, cli
from dolfinx_pfem.accuracy_figures import pareto_front
from dolfinx_pfem.errors import ConfigError
from dolfinx_pfem.run_processes import Ended

pytestmark = pytest.mark.serial


@pytest.mark.parametrize("name", sorted(accuracy.ACCURACY_STUDIES))
def test_each_study_turns_at_least_three_knobs_in_twelve_runs(name):
    runs = accuracy.variants(accuracy.ACCURACY_STUDIES[name])
    assert len(runs) >= 12 and len({r.label for r in runs}) == len(runs)
    knobs = {r.knob for r in runs}
    assert {"mesh", "time step", "scheme", "remesh", "law"} <= knobs
    assert sorted(r.mesh_factor for r in runs if r.knob == "mesh") == pytest.approx([0.5**0.5, 1.0, 2**0.5, 2.0])


def test_a_case_of_another_scene_is_refused():
    with pytest.raises(ConfigError, match="--case 'mill': a mill case, study accuracy-silo needs a silo case"):
        accuracy.variants(accuracy.ACCURACY_STUDIES["accuracy-silo"], "mill")


def test_reference_is_the_richardson_value_of_the_three_finest_meshes():
    """Runouts 0.3 + 0.2 f (f the mesh factor, first order): the reference is 0.3 and each run's error follows."""
    study = accuracy.ACCURACY_STUDIES["accuracy-column"]
    runs = accuracy.variants(study)
    summaries = {r.label: {"runout_m": 0.3 + 0.2 * r.mesh_factor, "final_height_m": 0.1} for r in runs}
    summaries["mesh-x2.00"]["runout_m"] = 99.0      # the coarsest mesh is not used
    refs = accuracy.references(study, runs, summaries)
    assert refs["runout_m"]["value"] == pytest.approx(0.3, abs=1e-12)
    assert refs["runout_m"]["from_runs"] == ["mesh-x0.71", "mesh-x1.00", "mesh-x1.41"]
    ended = {r.label: Ended(0, 1.0, 2.0, 100.0) for r in runs}
    rows = accuracy.rows_of(study, runs, ended, {k: (v, "") for k, v in summaries.items()}, refs, "column")
    base = next(row for row in rows if row["run"] == "mesh-x1.00")
    assert base["runout_m_error"] == pytest.approx(0.2 / 0.3) and base["built_in"] == "column"
    assert refs["final_height_m"]["value"] is not None and rows[0]["final_height_m_error"] == pytest.approx(0.0)


def test_pareto_front_keeps_only_runs_no_other_beats_on_both():
    points = [(1.0, 0.5), (2.0, 0.6), (3.0, 0.1), (4.0, 0.2), (5.0, 0.05)]
    assert pareto_front(points) == [(1.0, 0.5), (3.0, 0.1), (5.0, 0.05)]


@pytest.mark.parametrize("option", [["--values", "1"], ["--reuse"], ["--problems", "column"]])
def test_options_the_accuracy_study_does_not_take_exit_2(option, tmp_path, capsys):
    assert cli.main(["study", "accuracy-column", "--out", str(tmp_path / "acc"), *option]) == 2
    assert f"{option[0]} with study accuracy-column" in capsys.readouterr().err
    assert not (tmp_path / "acc").exists()

