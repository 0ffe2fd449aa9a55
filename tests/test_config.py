"""Case-file schema: defaults, overrides, round trip, and one clear error per bad input.

Pure Python (tomllib): no DOLFINx needed. These tests write only into pytest's tmp_path.
"""

import dataclasses
import math

import pytest

from dolfinx_pfem import config
from dolfinx_pfem.config import (
    Case,
    ColumnConfig,
    MillConfig,
    RodConfig,
    SiloConfig,
    builtin_cases,
    case_to_toml,
    load_case,
    schema_markdown,
)
from dolfinx_pfem.errors import ConfigError

pytestmark = pytest.mark.serial


@pytest.fixture
def write(tmp_path):
    """write(text, name="case") -> path of a temporary case file."""

    def _write(text: str, name: str = "case") -> str:
        path = tmp_path / f"{name}.toml"
        path.write_text(text, encoding="utf-8")
        return str(path)

    return _write


def error_of(source, overrides=()) -> str:
    with pytest.raises(ConfigError) as info:
        load_case(source, overrides)
    message = str(info.value)
    assert "\n" not in message, f"message is not one line: {message!r}"
    return message


# ---------------------------------------------------------------------- defaults
def test_silo_defaults(write):
    case = load_case(write('[case]\nscene = "silo"\n', name="my-silo"))
    assert isinstance(case, Case)
    assert case.name == "my-silo"  # default: the file stem
    assert case.scene == "silo" and case.model == "axisymmetric"
    assert case.gravity == 9.81 and case.description == ""
    assert case.silo == SiloConfig() and case.mill is None and case.column is None
    assert case.scene_config is case.silo
    assert case.material.density == 2300.0 and case.material.bulk_modulus == 60e6
    assert case.material.friction == 1.0 and case.material.relaxation_time == 2e-7
    assert case.time.dt == 2e-4 and case.time.adaptive is True
    assert case.solver.scheme == "implex" and case.solver.integrator == "backward_euler"
    assert case.solver.petsc_options == {"ksp_type": "preonly", "pc_type": "lu",
                                         "pc_factor_mat_solver_type": "mumps"}
    assert case.mesh.boundary == "material_surface" and case.mesh.remesh_every == 5
    assert case.contact.penalty == 10.0
    assert case.output.marker_heights is None and case.output.markers == 7
    assert case.silo.discharge_volume is None and case.silo.outlet_diameter == 0.48


@pytest.mark.parametrize("scene, cls", [("mill", MillConfig), ("column", ColumnConfig)])
def test_plane_strain_defaults(write, scene, cls):
    case = load_case(write(f'[case]\nscene = "{scene}"\n'))
    assert case.model == "plane_strain"
    assert getattr(case, scene) == cls()
    assert [s for s in ("silo", "mill", "column") if getattr(case, s) is not None] == [scene]


def test_model_can_be_chosen(write):
    case = load_case(write('[case]\nscene = "silo"\nmodel = "plane_strain"\nname = "x"\n'))
    assert case.model == "plane_strain" and case.name == "x"


def test_int_accepted_for_float_and_integral_float_for_int(write):
    case = load_case(write('[case]\nscene = "silo"\n[mesh]\nsize = 1\nremesh_every = 4.0\n'))
    assert case.mesh.size == 1.0 and isinstance(case.mesh.size, float)
    assert case.mesh.remesh_every == 4 and isinstance(case.mesh.remesh_every, int)


def test_non_adaptive_allows_dt_outside_bounds(write):
    case = load_case(write('[case]\nscene = "silo"\n[time]\nadaptive = false\ndt = 1e-2\n'))
    assert case.time.dt == 1e-2


def test_mill_rods(write):
    case = load_case(write('[case]\nscene = "mill"\n[[mill.rods]]\ndiameter = 0.02\ncount = 3\ndensity = 7800\n'))
    assert case.mill.rods == (RodConfig(diameter=0.02, count=3, density=7800.0),)


# ---------------------------------------------------------------------- overrides
def test_overrides_applied(write):
    path = write('[case]\nscene = "silo"\n[time]\nend = 2.0\n')
    case = load_case(path, [
        "time.end=3.5",
        "mesh.size = 0.2",
        "solver.scheme=implicit",          # bare string
        'mesh.boundary="alpha_shape"',     # quoted string
        "time.adaptive=false",
        "output.marker_heights=[1.0, 2, 3.5]",
        "silo.discharge_volume=10",
        "solver.petsc_options.ksp_type=gmres",
        "case.name=renamed",
    ])
    assert case.time.end == 3.5
    assert case.mesh.size == 0.2
    assert case.solver.scheme == "implicit"
    assert case.mesh.boundary == "alpha_shape"
    assert case.time.adaptive is False
    assert case.output.marker_heights == (1.0, 2.0, 3.5)
    assert case.silo.discharge_volume == 10.0
    # --set on a petsc option adds to the defaults
    assert case.solver.petsc_options == {"ksp_type": "gmres", "pc_type": "lu",
                                         "pc_factor_mat_solver_type": "mumps"}
    assert case.name == "renamed"


def test_override_validated_like_the_file(write):
    path = write('[case]\nscene = "silo"\n')
    assert "[time] dt = -1.0: must be > 0" in error_of(path, ["time.dt=-1.0"])
    assert 'size = "big"' in error_of(path, ["mesh.size=big"])
    assert "frction" in error_of(path, ["material.frction=1"])


def test_override_on_absent_scene_section(write):
    msg = error_of(write('[case]\nscene = "silo"\n'), ["mill.filling=0.5"])
    assert "[mill]" in msg and "silo" in msg


@pytest.mark.parametrize("item", ["mesh.size", "size=0.1", ".size=1", "mesh.=1", "=3"])
def test_malformed_override(write, item):
    msg = error_of(write('[case]\nscene = "silo"\n'), [item])
    assert "section.key=value" in msg and repr(item) in msg


# ---------------------------------------------------------------------- round trip
ROUND_TRIP = {
    "silo": '[case]\nscene = "silo"\ndescription = "tall silo"\n[silo]\ndischarge_volume = 2.5\n'
            '[output]\nmarker_heights = [0.5, 3.0]\n[solver.petsc_options]\nksp_type = "cg"\nksp_rtol = 1e-10\n'
            'ksp_max_it = 50\nksp_monitor = false\n',
    "mill": '[case]\nscene = "mill"\n[mill]\nlifters = 0\n[[mill.rods]]\ndiameter = 0.03\ncount = 2\n'
            'density = 7800.0\n[[mill.rods]]\ndiameter = 0.02\ncount = 5\ndensity = 7000\n',
    "column": '[case]\nscene = "column"\ngravity = 9.8\n[column]\nwidth = 0.1\n',
}


@pytest.mark.parametrize("scene", sorted(ROUND_TRIP))
def test_round_trip(write, tmp_path, scene):
    case = load_case(write(ROUND_TRIP[scene], name=scene))
    text = case_to_toml(case)
    again = load_case(write(text, name="resolved"))
    assert again == case  # name is written explicitly, so the new file stem does not matter
    # every key of every section present (defaults filled in), None values omitted
    for section in ("material", "time", "solver", "mesh", "contact", "output", scene):
        assert f"[{section}]" in text
    other_filling = {key for filling, keys in config.FILLING_KEYS.items()
                     if scene == "silo" and filling != case.silo.filling for key in keys}
    for f in dataclasses.fields(type(case.scene_config)):
        if getattr(case.scene_config, f.name) is not None:
            assert (f"{f.name} =" in text) != (f.name in other_filling), f.name   # the filling's keys only
    other_law = {key for law, keys in config.LAW_KEYS.items() if law != case.material.law for key in keys}
    for f in dataclasses.fields(config.MaterialConfig):
        assert (f"{f.name} =" in text) != (f.name in other_law), f.name   # the case's law's keys, all of them
    for other in {"silo", "mill", "column"} - {scene}:
        assert f"[{other}]" not in text


def test_case_to_toml_omits_none(write):
    text = case_to_toml(load_case(write('[case]\nscene = "silo"\n')))
    assert "discharge_volume" not in text and "marker_heights" not in text
    assert 'scene = "silo"' in text and 'model = "axisymmetric"' in text


# ---------------------------------------------------------------------- built-in cases
def test_builtin_cases_lists_every_toml():
    found = builtin_cases()
    expected = sorted(p.stem for p in config.CASES_DIR.glob("*.toml"))
    assert list(found) == expected
    for name, path in found.items():
        assert path.name == f"{name}.toml" and path.is_file()


def test_builtin_name_resolution(tmp_path, monkeypatch):
    cases = tmp_path / "cases"
    cases.mkdir()
    (cases / "beta.toml").write_text('[case]\nscene = "column"\n')
    (cases / "alpha.toml").write_text('[case]\nscene = "silo"\ndescription = "d"\n')
    monkeypatch.setattr(config, "CASES_DIR", cases)
    assert list(builtin_cases()) == ["alpha", "beta"]
    case = load_case("alpha")
    assert case.name == "alpha" and case.description == "d"
    msg = error_of("alpah")
    assert "'alpah'" in msg and "did you mean 'alpha'" in msg


# ---------------------------------------------------------------------- errors
SILO = '[case]\nscene = "silo"\n'
MILL = '[case]\nscene = "mill"\n'

BAD = [
    # (case file text, substrings the single-line message must contain)
    (SILO + "[materail]\ndensity = 1.0\n", ["[materail]", "unknown section", "'material'"]),
    (SILO + "[material]\nfrction = 0.5\n", ["[material] frction: unknown key (did you mean 'friction'?)"]),
    ('[case]\nscene = "silo"\nsecne = 1\n', ["[case] secne", "unknown key"]),
    ('scene = "silo"\n', ["scene", "unknown top-level key"]),
    (SILO + '[mesh]\nsize = "big"\n', ['[mesh] size = "big": expected a number, got string']),
    (SILO + "[mesh]\nsize = true\n", ["[mesh] size = true: expected a number, got boolean"]),
    (SILO + "[mesh]\nremesh_every = 2.5\n", ["[mesh] remesh_every = 2.5", "integer"]),
    (SILO + "[time]\nadaptive = 1\n", ["[time] adaptive = 1", "boolean"]),
    (SILO + "[mesh]\nsize = 0.0\n", ["[mesh] size = 0.0: must be > 0"]),
    (SILO + "[mesh]\nsize = -0.1\n", ["[mesh] size = -0.1: must be > 0"]),
    (SILO + "[mesh]\nsize = nan\n", ["[mesh] size = nan", "finite"]),
    (SILO + "[time]\ndt = -0.001\n", ["[time] dt = -0.001: must be > 0"]),
    (SILO + "[time]\ndt = 0\n", ["[time] dt = 0.0: must be > 0"]),
    (SILO + "[time]\ndt = 2.0\nend = 1.0\nadaptive = false\n", ["[time] dt = 2.0 s", "[time] end = 1.0 s"]),
    (SILO + "[time]\ndt = 0.01\n", ["[time] dt = 0.01 s", "[time] max_dt = 0.005 s"]),
    (SILO + "[material]\nfriction = -0.2\n", ["[material] friction = -0.2: must be >= 0"]),
    (SILO + "[silo]\nwall_friction = -1\n", ["[silo] wall_friction = -1.0: must be >= 0"]),
    (SILO + "[silo]\noutlet_diameter = 5.0\n",
     ["[silo] outlet_diameter = 5.0 m must be smaller than [silo] diameter = 4.2 m"]),
    (SILO + "[silo]\noutlet_edge_radius = 0.3\n", ["[silo] outlet_edge_radius = 0.3 m", "outlet_diameter = 0.48 m"]),
    (SILO + "[output]\nmarker_heights = [1.0, 7.0]\n", ["marker_heights[1] = 7.0 m", "fill_height = 6.4 m"]),
    (SILO + "[mesh]\nfine_size = 0.5\n", ["[mesh] fine_size = 0.5 m", "[mesh] size = 0.1 m"]),
    (MILL + "[mill]\nfilling = 1.5\n", ["[mill] filling = 1.5: must be < 1"]),
    (MILL + "[time]\nend = 0.6\n", ['[time] end = 0.6: scene "mill" does not read it', "[mill] revolutions"]),
    (MILL + "[output]\nmarkers = 3\n", ['[output] markers = 3: scene "mill" does not read it']),
    (SILO + "[output]\ncheckpoint_minutes = -1\n", ["[output] checkpoint_minutes = -1.0: must be >= 0"]),
    (MILL + "[mill]\nfilling = 0.0\n", ["[mill] filling = 0.0: must be > 0"]),
    (MILL + "[mill]\nfilling = 1\n", ["[mill] filling = 1.0: must be < 1"]),
    (MILL + "[mill]\nspeed_fraction = 2.5\n", ["[mill] speed_fraction = 2.5: must be <= 2"]),
    (MILL + "[mill]\nlifter_diameter = 0.1\n", ["[mill] lifter_diameter = 0.1 m", "[mill] diameter = 0.284 m"]),
    (MILL + "[[mill.rods]]\ndiameter = 0.02\ncount = 0\ndensity = 7800\n", ["[mill] rods[0] count = 0: must be >= 1"]),
    (MILL + "[[mill.rods]]\ndiameter = 0.02\ncount = 1\n", ["[mill] rods[0] density", "missing"]),
    (MILL + "[[mill.rods]]\ndiameter = 0.02\ncount = 1\ndensity = 1\ncolour = 1\n", ["[mill] rods[0] colour", "unknown key"]),
    (SILO + '[solver]\nscheme = "explicit"\n', ['[solver] scheme = "explicit": must be one of "implex", "implicit"']),
    (SILO + '[solver]\nintegrator = "newmrk"\n', ['[solver] integrator = "newmrk"', "did you mean 'newmark'"]),
    (SILO + '[mesh]\nboundary = "alpha"\n', ['[mesh] boundary = "alpha"', '"alpha_shape"']),
    (SILO + '[solver.petsc_options]\nksp_type = [1]\n', ["petsc_options.ksp_type = [1]"]),
    ('[case]\nscene = "sillo"\n', ['[case] scene = "sillo"', "did you mean 'silo'"]),
    ('[case]\nname = "x"\n', ["[case] scene", "required"]),
    ('[case]\nscene = "silo"\nmodel = "3d"\n', ['[case] model = "3d"', '"axisymmetric"']),
    (SILO + "[mill]\nfilling = 0.5\n", ["[mill]", 'does not belong to scene "silo"']),
]


@pytest.mark.parametrize("text, expected", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_bad_input(write, text, expected):
    msg = error_of(write(text))
    for part in expected:
        assert part in msg, f"{part!r} not in {msg!r}"


def test_toml_syntax_error_names_file_and_line(write):
    path = write('[case]\nscene = "silo"\n[mesh\nsize = 0.1\n', name="broken")
    msg = error_of(path)
    assert "broken.toml" in msg and "line 3" in msg and "invalid TOML" in msg


def test_missing_file(tmp_path):
    missing = str(tmp_path / "nope.toml")
    msg = error_of(missing)
    assert missing in msg and "not found" in msg


# ---------------------------------------------------------------------- schema table
def test_schema_markdown_documents_every_key():
    table = schema_markdown()
    lines = table.strip().splitlines()
    assert lines[0].startswith("| section | key | type | default | unit |")
    for section, cls in [("case", Case), ("material", config.MaterialConfig), ("time", config.TimeConfig),
                         ("solver", config.SolverConfig), ("mesh", config.MeshConfig),
                         ("contact", config.ContactConfig), ("output", config.OutputConfig),
                         ("silo", SiloConfig), ("mill", MillConfig), ("column", ColumnConfig)]:
        for f in dataclasses.fields(cls):
            if "doc" in f.metadata:
                assert f"| `[{section}]` | `{f.name}` |" in table, (section, f.name)
                assert f.metadata["doc"], (section, f.name)
    assert "kg/m³" in table and "| m |" in table


def test_every_numeric_default_is_valid():
    """The defaults themselves satisfy the documented ranges (the schema is self-consistent)."""
    for cls in (config.MaterialConfig, config.TimeConfig, config.SolverConfig, config.MeshConfig,
                config.ContactConfig, config.OutputConfig, SiloConfig, MillConfig, ColumnConfig):
        for f in dataclasses.fields(cls):
            m = f.metadata
            if m.get("kind") in ("float", "int") and isinstance(f.default, (int, float)):
                v = f.default
                assert math.isfinite(v)
                assert m["gt"] is None or v > m["gt"], (cls.__name__, f.name)
                assert m["ge"] is None or v >= m["ge"], (cls.__name__, f.name)
                assert m["lt"] is None or v < m["lt"], (cls.__name__, f.name)
                assert m["le"] is None or v <= m["le"], (cls.__name__, f.name)
