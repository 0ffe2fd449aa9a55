"""Case files: a typed TOML schema with defaults, units and allowed ranges in one place.

A case file is TOML (read with the standard library's :mod:`tomllib`)::

    [case]
    scene = "silo"              # required: "silo" | "column" | "mill"
    description = "Full-scale silo discharge"

    [time]
    dt = 2e-4

    [silo]
    outlet_diameter = 0.48

Every section and key is a field of one of the frozen dataclasses below; each field
carries its unit, its meaning and its allowed range in ``metadata`` (see :func:`param`).
That metadata is the single source for validation (:func:`load_case`), for the resolved
``case.toml`` (:func:`case_to_toml`) and for the documentation table
(:func:`schema_markdown`, printed by ``dolfinx-pfem keys``).

Every problem raises :class:`~dolfinx_pfem.errors.ConfigError` with one line naming the
key and the value, for example::

    [silo] outlet_diameter = 5.0 m must be smaller than [silo] diameter = 4.2 m
    [material] frction: unknown key (did you mean 'friction'?)
    [time] dt = -0.001: must be > 0
    [mesh] size = "big": expected a number, got string
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Sequence

from dolfinx_pfem.errors import ConfigError

__all__ = [
    "Case",
    "MaterialConfig",
    "TimeConfig",
    "SolverConfig",
    "MeshConfig",
    "ContactConfig",
    "OutputConfig",
    "SiloConfig",
    "MillConfig",
    "RodConfig",
    "ColumnConfig",
    "CASES_DIR",
    "SCENES",
    "load_case",
    "builtin_cases",
    "case_to_toml",
    "schema_markdown",
]

CASES_DIR = Path(str(resources.files("dolfinx_pfem") / "cases"))  # package data: the built-in cases
SCENES = ("silo", "column", "mill")
MATERIAL_LAWS = ("drucker_prager", "mu_i")
LAW_KEYS = {"drucker_prager": ("friction", "cohesion", "relaxation_time"),
            "mu_i": ("mu_static", "mu_dynamic", "inertial_number_ref", "grain_diameter", "grain_density",
                     "nonlocal_amplitude")}
OPTIONAL_LAW_KEYS = ("nonlocal_amplitude",)
"""The [material] keys each flow law reads; the other law's keys are refused."""
FILLINGS = ("gravity_ramp", "layers")
FILLING_KEYS = {"gravity_ramp": ("fill_time",), "layers": ("fill_rate", "fill_layers")}
"""The [silo] keys each way of filling reads; the other's keys are refused."""

_REQUIRED = object()  # marker default for keys that must be given


# --------------------------------------------------------------------------------------
# Field declaration helper
# --------------------------------------------------------------------------------------
def param(
    default: Any = None,
    *,
    doc: str,
    unit: str = "",
    kind: str | None = None,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: Sequence[str] | None = None,
    rule: str = "",
    factory: Any = None,
) -> Any:
    """Declare one case-file key.

    kind: "float" | "int" | "bool" | "str" | "float_list" | "str_map" | "rods";
    inferred from ``default`` when omitted. ``gt/ge/lt/le`` are the simple range checks,
    ``choices`` the allowed strings; ``rule`` documents cross-key rules checked in
    ``_check_cross``. ``factory`` gives a mutable default.
    """
    if kind is None:
        probe = factory() if factory is not None else default
        kind = {bool: "bool", int: "int", float: "float", str: "str"}.get(type(probe))
        if kind is None:
            raise TypeError(f"cannot infer the kind of {probe!r}")
    meta = {
        "doc": doc,
        "unit": unit,
        "kind": kind,
        "gt": gt,
        "ge": ge,
        "lt": lt,
        "le": le,
        "choices": tuple(choices) if choices else None,
        "rule": rule,
    }
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def _default_petsc_options() -> dict[str, str | int | float | bool]:
    return {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


# --------------------------------------------------------------------------------------
# Schema
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MaterialConfig:
    """Granular material: hypoelastic-plastic law of the paper (Box 1)."""

    density: float = param(2300.0, unit="kg/m³", gt=0, doc="bulk density ρ")
    bulk_modulus: float = param(60e6, unit="Pa", gt=0, doc="a1 in κ(p) = a1 + a2·p_c")
    bulk_modulus_slope: float = param(0.0, unit="1", ge=0, doc="a2 in κ(p) = a1 + a2·p_c")
    shear_modulus: float = param(7e6, unit="Pa", gt=0, doc="elastic shear modulus G")
    law: str = param("drucker_prager", choices=MATERIAL_LAWS,
                     doc="flow law: the paper's Drucker–Prager with Duvaut–Lions relaxation, or the rate-dependent "
                         "μ(I) rheology", rule="each law's keys only (friction, cohesion, relaxation_time for "
                                               "drucker_prager; mu_* , inertial_number_ref, grain_* for mu_i)")
    friction: float = param(1.0, unit="1", ge=0, doc="b1, internal friction coefficient of the yield function")
    cohesion: float = param(0.0, unit="Pa", ge=0, doc="b2, cohesion of the yield function")
    relaxation_time: float = param(2e-7, unit="s", gt=0, doc="viscoplastic relaxation time")
    mu_static: float | None = param(None, kind="float", unit="1", ge=0, doc="μs, friction coefficient τ/P at I → 0 "
                                    "(mu_i; b1 = √2 μs)", rule="required with law = mu_i")
    mu_dynamic: float | None = param(None, kind="float", unit="1", ge=0, doc="μ2, friction coefficient as I → ∞ "
                                     "(mu_i)", rule="> mu_static; required with law = mu_i")
    inertial_number_ref: float | None = param(None, kind="float", unit="1", gt=0, doc="I0 of μ(I) = μs + (μ2 − μs)"
                                              "/(1 + I0/I) (mu_i)", rule="required with law = mu_i")
    grain_diameter: float | None = param(None, kind="float", unit="m", gt=0, doc="grain diameter d in I = γ̇ d/√(P/ρs)"
                                         " (mu_i)", rule="required with law = mu_i")
    grain_density: float | None = param(None, kind="float", unit="kg/m³", gt=0, doc="intrinsic grain density ρs in "
                                        "I (mu_i)", rule="required with law = mu_i")
    nonlocal_amplitude: float | None = param(None, kind="float", unit="1", ge=0, doc="A of the fluidity's cooperativity "
                                             "length ℓ = A d (mu_i; absent or 0: the local law)", rule="mu_i only")


@dataclass(frozen=True)
class TimeConfig:
    """Time stepping."""

    dt: float = param(2e-4, unit="s", gt=0, doc="(initial) time step",
                      rule="min_dt ≤ dt ≤ max_dt when adaptive; dt ≤ end")
    end: float = param(1.0, unit="s", gt=0, doc="simulated end time (silo, column; the mill runs ramp_time + revolutions)")
    adaptive: bool = param(True, doc="adapt the time step to the flow")
    max_dt: float = param(5e-3, unit="s", gt=0, doc="largest adaptive time step")
    min_dt: float = param(1e-6, unit="s", gt=0, doc="smallest adaptive time step", rule="≤ max_dt")
    travel_limit: str = param("speed", choices=("speed", "deformation"),
                              doc="adaptive Δt: no node travels more than 0.2 of its element's size per step "
                                  "(speed), or no element deforms by more (deformation: node velocities relative "
                                  "to the element's mean; a body turning rigidly is not limited)")


@dataclass(frozen=True)
class SolverConfig:
    """Nonlinear and linear solvers."""

    scheme: str = param("implex", choices=("implex", "implicit"),
                        doc="constitutive integration: IMPL-EX (one linear solve per step) or implicit Newton")
    integrator: str = param("backward_euler", choices=("backward_euler", "newmark"),
                            doc="time integrator of the momentum equation")
    bossak_alpha: float = param(-0.1, unit="1", ge=-1.0 / 3.0, le=0.0,
                                doc="Bossak α_B of the newmark integrator (0: trapezoidal rule, no numerical "
                                    "damping; < 0 damps high frequencies)")
    petsc_options: dict = param(kind="str_map", factory=_default_petsc_options,
                                doc="PETSc options (str → str | int | float | bool); a table replaces the "
                                    "default, `--set solver.petsc_options.KEY=V` adds to it")
    max_iterations: int = param(25, ge=1, doc="Newton iterations per step (implicit scheme)")
    tolerance: float = param(1e-6, unit="1", gt=0,
                             doc="Newton tolerance: residual norm relative to the weight's load vector (implicit scheme)")


@dataclass(frozen=True)
class MeshConfig:
    """PFEM meshing."""

    size: float = param(0.1, unit="m", gt=0, doc="element size in the bulk")
    fine_size: float = param(0.025, unit="m", gt=0, rule="≤ size", doc="element size near outlets and walls")
    remesh_every: int = param(5, ge=1, doc="time steps between re-triangulations")
    boundary: str = param("material_surface", choices=("material_surface", "alpha_shape"),
                          doc="free-surface detection: tracked material surface (paper) or alpha shape")
    alpha: float = param(1.4, unit="1", gt=0,
                         doc="alpha shape (boundary = \"alpha_shape\"): keep triangles of circumradius < alpha · size")
    min_quality: float = param(0.3, unit="1", gt=0, lt=1,
                               doc="element quality below which the mesh is rebuilt")
    merge_factor: float = param(0.0, unit="1", ge=0, le=2,
                                doc="merge the material where two free-surface portions meet (a slit, a landing "
                                    "cascade) across gaps narrower than merge_factor · size, the free surface nearby "
                                    "giving the gap's volume back (0: never)")
    cell_transfer: str = param("containing_cell", choices=("containing_cell", "projection"),
                               doc="history transfer at a remesh: value of the old cell containing the new "
                                   "centroid (sharp, not conservative) or conservative projection (smears)")


@dataclass(frozen=True)
class ContactConfig:
    """Contact with rigid tools (Nitsche)."""

    penalty: float = param(10.0, unit="1", gt=0, doc="Nitsche parameter γ0 (scaled by E/h)")
    recovery_speed: float | None = param(None, kind="float", unit="m/s", gt=0,
                                         doc="largest speed at which a penetration of a tool is pushed back out "
                                             "(absent: all of it in one step)")


@dataclass(frozen=True)
class OutputConfig:
    """What a run writes."""

    every: float = param(0.05, unit="s", gt=0, doc="simulated time between snapshots")
    markers: int = param(7, ge=0, doc="number of horizontal marker layers (silo)")
    marker_heights: tuple | None = param(None, kind="float_list", unit="m",
                                         rule="each in (0, [silo] fill_height)",
                                         doc="explicit marker heights; absent = evenly spaced")
    fields: bool = param(True, doc="write VTK field snapshots")
    figures: bool = param(True, doc="write PNG figures")
    checkpoint_minutes: float = param(30.0, unit="min", ge=0,
                                      doc="wall-clock time between checkpoints, written at a remesh "
                                          "(`dolfinx-pfem resume DIR` continues from the last; 0: none)")


@dataclass(frozen=True)
class SiloConfig:
    """Scene `silo`: flat-bottomed cylindrical silo with a concentric outlet."""

    diameter: float = param(4.2, unit="m", gt=0, doc="silo diameter")
    fill_height: float = param(6.4, unit="m", gt=0, doc="initial height of the granular fill")
    outlet_diameter: float = param(0.48, unit="m", gt=0, rule="< diameter", doc="outlet diameter")
    outlet_edge_radius: float = param(0.04, unit="m", ge=0, rule="< outlet_diameter / 2",
                                      doc="rounding radius of the outlet edge")
    outlet_open_time: float = param(0.5, unit="s", ge=0,
                                    doc="time at which the outlet opens (settling before); with layers, counted "
                                        "from the end of filling")
    filling: str = param("gravity_ramp", choices=FILLINGS,
                         rule="each filling's keys only (fill_time for gravity_ramp; fill_rate, fill_layers for "
                              "layers)",
                         doc="how the fill is placed: whole, with gravity ramped over fill_time, or in flat layers "
                             "from the top at fill_rate")
    fill_time: float = param(0.25, unit="s", ge=0, rule="≤ outlet_open_time",
                             doc="gravity ramps from 0 to g over this time: gradual filling, which mobilises the "
                                 "wall friction as in a filled silo (0: the fill is released at once; gravity_ramp)")
    fill_rate: float | None = param(None, kind="float", unit="m³/s", gt=0, rule="required with filling = layers",
                                    doc="volume filled per second, whole silo (per metre of slot length in plane "
                                        "strain; layers)")
    fill_layers: int = param(10, ge=1, doc="number of flat layers the fill is placed in (layers)")
    wall_friction: float = param(0.6, unit="1", ge=0, doc="Coulomb friction coefficient μ at the walls")
    discharge_volume: float | None = param(None, kind="float", unit="m³", gt=0,
                                           doc="stop when this volume has left; absent = run to [time] end")


@dataclass(frozen=True)
class RodConfig:
    """One family of grinding rods in the mill (an entry of `[[mill.rods]]`)."""

    diameter: float = param(_REQUIRED, kind="float", unit="m", gt=0, doc="rod diameter")
    count: int = param(_REQUIRED, kind="int", ge=1, doc="number of rods")
    density: float = param(_REQUIRED, kind="float", unit="kg/m³", gt=0, doc="rod density")


@dataclass(frozen=True)
class MillConfig:
    """Scene `mill`: tumbling mill with lifters (plane strain)."""

    diameter: float = param(0.284, unit="m", gt=0, doc="inner drum diameter")
    depth: float = param(0.441, unit="m", gt=0, doc="drum depth (scales torque and power)")
    lifters: int = param(8, ge=0, doc="number of lifter bars")
    lifter_diameter: float = param(0.025, unit="m", gt=0, rule="< diameter / 4", doc="lifter bar diameter")
    filling: float = param(0.35, unit="1", gt=0, lt=1, doc="fraction of the drum volume filled")
    speed_fraction: float = param(0.65, unit="1", gt=0, le=2, doc="rotation speed as a fraction of critical speed")
    ramp_time: float = param(2.0, unit="s", ge=0, doc="time to ramp the speed up from rest")
    revolutions: float = param(2.0, unit="1", gt=0, doc="revolutions to simulate at full speed")
    wall_friction: float = param(0.3, unit="1", ge=0, doc="Coulomb friction coefficient μ at drum and lifters")
    step_angle: float | None = param(None, kind="float", unit="rad", gt=0,
                                     doc="largest drum rotation per time step at the target speed: Δt ≤ "
                                         "step_angle/ω as well as [time] max_dt (absent: max_dt alone)")
    rods: tuple = param(kind="rods", factory=tuple,
                        doc="rod charge: array of tables {diameter (m) > 0, count ≥ 1, density (kg/m³) > 0}")


@dataclass(frozen=True)
class ColumnConfig:
    """Scene `column`: collapse of a granular column on a rough floor (plane strain)."""

    width: float = param(0.2, unit="m", gt=0, doc="initial column width")
    height: float = param(0.2, unit="m", gt=0, doc="initial column height")
    floor_friction: float = param(0.5, unit="1", ge=0, doc="Coulomb friction coefficient μ at the floor")


@dataclass(frozen=True)
class Case:
    """A resolved case: every default filled in, every value checked.

    Exactly one of ``silo``/``mill``/``column`` is set: the one named by ``scene``.
    """

    name: str = param("", doc="case name (default: the file stem)")
    scene: str = param(_REQUIRED, kind="str", choices=SCENES, doc="scene to run (required)")
    model: str = param("", choices=("axisymmetric", "plane_strain"),
                       doc="kinematic model (default: axisymmetric for silo, plane_strain otherwise)")
    gravity: float = param(9.81, unit="m/s²", gt=0, doc="gravitational acceleration")
    description: str = param("", doc="one-line description shown by `dolfinx-pfem cases`")
    material: MaterialConfig = field(default_factory=MaterialConfig)
    time: TimeConfig = field(default_factory=TimeConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    mesh: MeshConfig = field(default_factory=MeshConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    silo: SiloConfig | None = None
    mill: MillConfig | None = None
    column: ColumnConfig | None = None

    @property
    def scene_config(self) -> SiloConfig | MillConfig | ColumnConfig:
        """The configuration section of this case's scene."""
        return getattr(self, self.scene)


# Sections of a case file, in file order.  "case" holds the top-level keys of Case.
_SECTIONS: dict[str, type] = {
    "material": MaterialConfig,
    "time": TimeConfig,
    "solver": SolverConfig,
    "mesh": MeshConfig,
    "contact": ContactConfig,
    "output": OutputConfig,
}
_SCENE_SECTIONS: dict[str, type] = {"silo": SiloConfig, "column": ColumnConfig, "mill": MillConfig}
_CASE_KEYS = ("name", "scene", "model", "gravity", "description")
_ALL_SECTIONS = ("case", *_SECTIONS, *_SCENE_SECTIONS)
_DEFAULT_MODEL = {"silo": "axisymmetric", "column": "plane_strain", "mill": "plane_strain"}
#: Keys of the common sections a scene does not read, and what sets that quantity instead: given, they are an error
#: (a user setting them expects an effect).
_NOT_READ_BY_SCENE = {
    "mill": (("time", "end", "its length is [mill] ramp_time plus [mill] revolutions at the full speed"),
             ("output", "markers", "the mill has no marker layers"),
             ("output", "marker_heights", "the mill has no marker layers")),
}


def _fields(cls: type) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls) if "kind" in f.metadata}


# --------------------------------------------------------------------------------------
# Value formatting and checking
# --------------------------------------------------------------------------------------
def _fmt(value: Any) -> str:
    """A value as it would be written in TOML (for messages)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_fmt(v)}" for k, v in value.items()) + "}"
    return str(value)


def _toml_type(value: Any) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)):
        return "array"
    if isinstance(value, dict):
        return "table"
    return type(value).__name__  # dates and times


def _suggest(name: str, candidates: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _number(where: str, value: Any, *, integer: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        what = "an integer" if integer else "a number"
        raise ConfigError(f"{where} = {_fmt(value)}: expected {what}, got {_toml_type(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where} = {_fmt(value)}: must be a finite number")
    if integer:
        if isinstance(value, float):
            if not value.is_integer():
                raise ConfigError(f"{where} = {_fmt(value)}: expected an integer, got float")
            value = int(value)
        return value
    return float(value)


def _check_range(where: str, value: float, meta: dict) -> None:
    for op, bound, ok in (
        (">", meta["gt"], lambda v, b: v > b),
        ("≥", meta["ge"], lambda v, b: v >= b),
        ("<", meta["lt"], lambda v, b: v < b),
        ("≤", meta["le"], lambda v, b: v <= b),
    ):
        if bound is not None and not ok(value, bound):
            ascii_op = {"≥": ">=", "≤": "<="}.get(op, op)
            raise ConfigError(f"{where} = {_fmt(value)}: must be {ascii_op} {_fmt_bound(bound)}")


def _fmt_bound(bound: float) -> str:
    return str(int(bound)) if float(bound).is_integer() else f"{bound:.6g}"


def _convert(section: str, key: str, value: Any, meta: dict) -> Any:
    """Check the type and simple range of one value; return it in its Python form."""
    where = f"[{section}] {key}"
    kind = meta["kind"]
    if kind in ("float", "int"):
        value = _number(where, value, integer=kind == "int")
        _check_range(where, value, meta)
    elif kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {_fmt(value)}: expected a boolean (true or false), got {_toml_type(value)}")
    elif kind == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{where} = {_fmt(value)}: expected a string, got {_toml_type(value)}")
        if meta["choices"] and value not in meta["choices"]:
            allowed = ", ".join(_fmt(c) for c in meta["choices"])
            raise ConfigError(f"{where} = {_fmt(value)}: must be one of {allowed}{_suggest(value, meta['choices'])}")
    elif kind == "float_list":
        if not isinstance(value, list):
            raise ConfigError(f"{where} = {_fmt(value)}: expected an array of numbers, got {_toml_type(value)}")
        out = []
        for i, v in enumerate(value):
            v = _number(f"{where}[{i}]", v, integer=False)
            _check_range(f"{where}[{i}]", v, meta)
            out.append(v)
        value = tuple(out)
    elif kind == "str_map":
        if not isinstance(value, dict):
            raise ConfigError(f"{where} = {_fmt(value)}: expected a table, got {_toml_type(value)}")
        for k, v in value.items():
            if not isinstance(v, (str, int, float, bool)):
                raise ConfigError(
                    f"{where}.{k} = {_fmt(v)}: expected a string, number or boolean, got {_toml_type(v)}")
        value = dict(value)
    elif kind == "rods":
        if not isinstance(value, list):
            raise ConfigError(f"{where} = {_fmt(value)}: expected an array of tables, got {_toml_type(value)}")
        rods = []
        for i, item in enumerate(value):
            if not isinstance(item, dict):
                raise ConfigError(f"{where}[{i}] = {_fmt(item)}: expected a table, got {_toml_type(item)}")
            rods.append(_build(RodConfig, f"{section}] {key}[{i}", item))
        value = tuple(rods)
    else:  # pragma: no cover - schema error
        raise TypeError(kind)
    return value


def _build(cls: type, section: str, table: dict) -> Any:
    """Build one section dataclass from its raw table: unknown keys, types and ranges."""
    known = _fields(cls)
    for key in table:
        if key not in known:
            raise ConfigError(f"[{section}] {key}: unknown key{_suggest(key, known)}")
    kwargs = {}
    for name, f in known.items():
        if name in table:
            kwargs[name] = _convert(section, name, table[name], f.metadata)
        elif f.default is _REQUIRED:
            raise ConfigError(f"[{section}] {name}: required key is missing")
    return cls(**kwargs)


# --------------------------------------------------------------------------------------
# Cross-key rules
# --------------------------------------------------------------------------------------
def _q(section: str, key: str, value: Any, unit: str = "") -> str:
    return f"[{section}] {key} = {_fmt(value)}" + (f" {unit}" if unit else "")


def _check_law_keys(table: dict) -> None:
    """Each law's keys only, and all of μ(I)'s: a key of the other law would be silently ignored."""
    law = table.get("law", "drucker_prager")
    if law not in MATERIAL_LAWS:
        return  # `_build` names the bad choice
    for other, keys in LAW_KEYS.items():
        for key in keys:
            if other != law and key in table:
                raise ConfigError(f"{_q('material', key, table[key])}: not read by {_q('material', 'law', law)} "
                                  f"(it belongs to law = {_fmt(other)})")
    if law == "mu_i":
        for key in LAW_KEYS["mu_i"]:
            if key not in table and key not in OPTIONAL_LAW_KEYS:
                raise ConfigError(f"[material] {key}: required key is missing (law = \"mu_i\")")


def _check_filling_keys(table: dict) -> None:
    """Each way of filling's keys only, and the layers' fill rate: a key of the other would be silently ignored."""
    filling = table.get("filling", "gravity_ramp")
    if filling not in FILLINGS:
        return  # `_build` names the bad choice
    for other, keys in FILLING_KEYS.items():
        for key in keys:
            if other != filling and key in table:
                raise ConfigError(f"{_q('silo', key, table[key])}: not read by {_q('silo', 'filling', filling)} "
                                  f"(it belongs to filling = {_fmt(other)})")
    if filling == "layers" and "fill_rate" not in table:
        raise ConfigError('[silo] fill_rate: required key is missing (filling = "layers")')


def _check_cross(case: Case) -> None:
    material = case.material
    if material.law == "mu_i":
        if material.mu_dynamic <= material.mu_static:
            raise ConfigError(f"{_q('material', 'mu_dynamic', material.mu_dynamic)} must exceed "
                              f"{_q('material', 'mu_static', material.mu_static)}")
        if case.solver.scheme == "implicit":
            raise ConfigError(f"{_q('solver', 'scheme', 'implicit')}: the implicit scheme needs law = "
                              "\"drucker_prager\" (its consistent tangent); μ(I) runs with scheme = \"implex\"")
    t = case.time
    if t.dt > t.end:
        raise ConfigError(f"{_q('time', 'dt', t.dt, 's')} must not exceed {_q('time', 'end', t.end, 's')}")
    if t.min_dt > t.max_dt:
        raise ConfigError(f"{_q('time', 'min_dt', t.min_dt, 's')} must not exceed {_q('time', 'max_dt', t.max_dt, 's')}")
    if t.adaptive:
        if t.dt > t.max_dt:
            raise ConfigError(f"{_q('time', 'dt', t.dt, 's')} must not exceed {_q('time', 'max_dt', t.max_dt, 's')} "
                              "(or set [time] adaptive = false)")
        if t.dt < t.min_dt:
            raise ConfigError(f"{_q('time', 'dt', t.dt, 's')} must not be below {_q('time', 'min_dt', t.min_dt, 's')} "
                              "(or set [time] adaptive = false)")
    m = case.mesh
    if m.fine_size > m.size:
        raise ConfigError(f"{_q('mesh', 'fine_size', m.fine_size, 'm')} must not exceed {_q('mesh', 'size', m.size, 'm')}")
    if case.silo is not None:
        s = case.silo
        if s.outlet_diameter >= s.diameter:
            raise ConfigError(f"{_q('silo', 'outlet_diameter', s.outlet_diameter, 'm')} must be smaller than "
                              f"{_q('silo', 'diameter', s.diameter, 'm')}")
        if s.outlet_edge_radius >= s.outlet_diameter / 2:
            raise ConfigError(f"{_q('silo', 'outlet_edge_radius', s.outlet_edge_radius, 'm')} must be smaller than "
                              f"half of {_q('silo', 'outlet_diameter', s.outlet_diameter, 'm')}")
        if s.filling == "gravity_ramp" and s.fill_time > s.outlet_open_time:
            raise ConfigError(f"{_q('silo', 'fill_time', s.fill_time, 's')} must not exceed "
                              f"{_q('silo', 'outlet_open_time', s.outlet_open_time, 's')}")
        for i, h in enumerate(case.output.marker_heights or ()):
            if not 0 < h < s.fill_height:
                raise ConfigError(f"{_q('output', f'marker_heights[{i}]', h, 'm')} must lie in (0, "
                                  f"{_q('silo', 'fill_height', s.fill_height, 'm')})")
    if case.mill is not None:
        mi = case.mill
        if mi.lifter_diameter >= mi.diameter / 4:
            raise ConfigError(f"{_q('mill', 'lifter_diameter', mi.lifter_diameter, 'm')} must be smaller than "
                              f"a quarter of {_q('mill', 'diameter', mi.diameter, 'm')}")
        for i, rod in enumerate(mi.rods):
            if rod.diameter >= mi.diameter / 2:
                raise ConfigError(f"{_q('mill', f'rods[{i}] diameter', rod.diameter, 'm')} must be smaller than "
                                  f"half of {_q('mill', 'diameter', mi.diameter, 'm')}")


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------
def builtin_cases() -> dict[str, Path]:
    """Built-in cases: name → path of the package's ``cases/<name>.toml``, sorted by name."""
    if not CASES_DIR.is_dir():
        return {}
    return {p.stem: p for p in sorted(CASES_DIR.glob("*.toml"), key=lambda p: p.stem)}


def _resolve_source(source: str | os.PathLike) -> Path:
    text = os.fspath(source)
    path = Path(text)
    looks_like_path = text.endswith(".toml") or os.sep in text or "/" in text or path.exists()
    if looks_like_path:
        if not path.is_file():
            raise ConfigError(f"case file {text!r}: not found")
        return path
    cases = builtin_cases()
    if text in cases:
        return cases[text]
    names = ", ".join(cases) or "none"
    raise ConfigError(f"case {text!r}: no such built-in case{_suggest(text, list(cases))} "
                      f"(built-in: {names}; or give a path to a .toml file)")


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"case file {str(path)!r}: cannot read ({exc.strerror})") from None


def _parse_literal(text: str) -> Any:
    """An override value: a TOML literal (number, bool, string, array, inline table) or a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def _apply_override(raw: dict, item: str) -> None:
    key, eq, value = item.partition("=")
    key = key.strip()
    parts = [p.strip() for p in key.split(".")]
    if not eq or len(parts) < 2 or not all(parts):
        raise ConfigError(f"--set {item!r}: expected section.key=value")
    section = parts[0]
    if section not in _ALL_SECTIONS:
        raise ConfigError(f"--set {item!r}: unknown section [{section}]{_suggest(section, _ALL_SECTIONS)}")
    if section in _SCENE_SECTIONS and section not in raw:
        scene = raw.get("case", {}).get("scene") if isinstance(raw.get("case"), dict) else None
        if scene != section:
            raise ConfigError(f"--set {item!r}: section [{section}] does not belong to scene {_fmt(scene)}")
    table = raw.setdefault(section, {})
    if not isinstance(table, dict):
        raise ConfigError(f"--set {item!r}: [{section}] is not a table")
    if parts[:2] == ["solver", "petsc_options"] and len(parts) > 2 and "petsc_options" not in table:
        table["petsc_options"] = _default_petsc_options()  # --set adds to the default options
    for part in parts[1:-1]:
        sub = table.setdefault(part, {})
        if not isinstance(sub, dict):
            raise ConfigError(f"--set {item!r}: [{section}] {part} is not a table")
        table = sub
    table[parts[-1]] = _parse_literal(value)


def _from_raw(raw: dict, default_name: str) -> Case:
    for key, value in raw.items():
        if key not in _ALL_SECTIONS:
            if isinstance(value, dict):
                raise ConfigError(f"[{key}]: unknown section{_suggest(key, _ALL_SECTIONS)}")
            raise ConfigError(f"{key} = {_fmt(value)}: unknown top-level key (put case keys under [case])")
        if not isinstance(value, dict):
            raise ConfigError(f"{key} = {_fmt(value)}: expected a [{key}] table, got {_toml_type(value)}")

    top = dict(raw.get("case", {}))
    case_fields = _fields(Case)
    for key in top:
        if key not in case_fields:
            raise ConfigError(f"[case] {key}: unknown key{_suggest(key, case_fields)}")
    if "scene" not in top:
        raise ConfigError(f"[case] scene: required key is missing (one of {', '.join(_fmt(s) for s in SCENES)})")
    values = {k: _convert("case", k, top[k], case_fields[k].metadata) for k in top if k != "model"}
    scene = values["scene"]
    values.setdefault("name", default_name)
    if not values["name"]:
        raise ConfigError('[case] name = "": must not be empty')
    if "model" in top:
        values["model"] = _convert("case", "model", top["model"], case_fields["model"].metadata)
    else:
        values["model"] = _DEFAULT_MODEL[scene]

    for other in _SCENE_SECTIONS:
        if other != scene and other in raw:
            raise ConfigError(f"[{other}]: section does not belong to scene {_fmt(scene)}")
    for section, key, instead in _NOT_READ_BY_SCENE.get(scene, ()):
        if key in raw.get(section, {}):
            raise ConfigError(f"[{section}] {key} = {_fmt(raw[section][key])}: scene {_fmt(scene)} does not read "
                              f"it ({instead})")
    _check_law_keys(raw.get("material", {}))
    if scene == "silo":
        _check_filling_keys(raw.get("silo", {}))
    sections = {name: _build(cls, name, raw.get(name, {})) for name, cls in _SECTIONS.items()}
    sections[scene] = _build(_SCENE_SECTIONS[scene], scene, raw.get(scene, {}))
    case = Case(**values, **sections)
    _check_cross(case)
    return case


def load_case(source: str | os.PathLike, overrides: Sequence[str] = ()) -> Case:
    """Read, override and validate a case.

    ``source`` is a built-in case name (``dolfinx_pfem/cases/<name>.toml``) or a path to a TOML file.
    ``overrides`` are ``"section.key=value"`` strings (value parsed as a TOML literal, else
    taken as a bare string), applied before validation. Raises ConfigError.
    """
    path = _resolve_source(source)
    raw = _read_toml(path)
    if isinstance(overrides, str):
        overrides = [overrides]
    for item in overrides:
        _apply_override(raw, item)
    return _from_raw(raw, path.stem)


# --------------------------------------------------------------------------------------
# Writing and documenting
# --------------------------------------------------------------------------------------
def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if getattr(value, f.name) is not None}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def case_to_dict(case: Case) -> dict:
    """The resolved case as nested plain dicts, in case-file layout (None values omitted)."""
    out: dict[str, Any] = {"case": {k: getattr(case, k) for k in _CASE_KEYS}}
    for name in (*_SECTIONS, *_SCENE_SECTIONS):
        sec = getattr(case, name)
        if sec is not None:
            out[name] = _plain(sec)
    for section, key, _ in _NOT_READ_BY_SCENE.get(case.scene, ()):
        out[section].pop(key, None)
    for law, keys in LAW_KEYS.items():
        if law != case.material.law:
            for key in keys:
                out["material"].pop(key, None)
    if case.silo is not None:
        for filling, keys in FILLING_KEYS.items():
            if filling != case.silo.filling:
                for key in keys:
                    out["silo"].pop(key, None)
    return out


def case_to_toml(case: Case) -> str:
    """The resolved case as TOML text: every default filled in, None values omitted."""
    import tomli_w  # Debian python3-tomli-w

    return tomli_w.dumps(case_to_dict(case))


def _fmt_default(f: dataclasses.Field) -> str:
    if f.default is _REQUIRED:
        return "required"
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        value = f.default_factory()  # type: ignore[misc]
        return "`[]`" if value == () else f"`{_fmt(value)}`"
    if f.default is None:
        return "absent"
    if f.name == "name" and f.default == "":
        return "file stem"
    if f.name == "model" and f.default == "":
        return "by scene"
    return f"`{_fmt(f.default)}`"


def _fmt_rule(meta: dict) -> str:
    parts = []
    for op, key in ((">", "gt"), ("≥", "ge"), ("<", "lt"), ("≤", "le")):
        if meta[key] is not None:
            parts.append(f"{op} {_fmt_bound(meta[key])}")
    if meta["choices"]:
        parts.append(" \\| ".join(f'`"{c}"`' for c in meta["choices"]))
    if meta["rule"]:
        parts.append(meta["rule"])
    return "; ".join(parts)


_KIND_NAMES = {"float": "float", "int": "int", "bool": "bool", "str": "string",
               "float_list": "array of floats", "str_map": "table", "rods": "array of tables"}


def schema_markdown() -> str:
    """A Markdown table of every section, key, type, default, unit, allowed values and meaning."""
    rows = ["| section | key | type | default | unit | allowed | meaning |",
            "|---|---|---|---|---|---|---|"]

    def add(section: str, cls: type) -> None:
        for f in _fields(cls).values():
            m = f.metadata
            doc = m["doc"].replace("|", "\\|")
            rows.append(f"| `[{section}]` | `{f.name}` | {_KIND_NAMES[m['kind']]} | {_fmt_default(f)} | "
                        f"{m['unit'] or ''} | {_fmt_rule(m)} | {doc} |")

    add("case", Case)
    for name, cls in _SECTIONS.items():
        add(name, cls)
    for name, cls in _SCENE_SECTIONS.items():
        add(name, cls)
    add("mill] rods[i", RodConfig)
    return "\n".join(rows) + "\n"
