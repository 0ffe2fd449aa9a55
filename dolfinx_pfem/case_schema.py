"""The case-file schema: every section a frozen dataclass, every key a field with its meaning.

Each field carries its kind, default, unit, allowed range or choices and a one-line meaning in its
``metadata`` (see :func:`param`); the section tables below say which dataclass reads which ``[section]``.
That metadata is the single source for validation (`config.load_case`), for the resolved ``case.toml``
(`case_text.case_to_toml`) and for the documentation table (`case_text.schema_markdown`, printed by
``dolfinx-pfem keys``; docs/keys.md is that table, tests/test_docs.py holds it so). Units are SI, each key's
in its ``unit``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Sequence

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

REQUIRED = object()  # marker default for keys that must be given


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
    ``choices`` the allowed strings; ``rule`` documents cross-key rules checked by
    `config.load_case`. ``factory`` gives a mutable default.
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


def default_petsc_options() -> dict[str, str | int | float | bool]:
    return {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


def _mu_i_key(unit: str, doc: str, rule: str = "required with law = mu_i", **bounds):
    """A [material] key of the μ(I) law: a float, absent unless given, required with law = mu_i."""
    return param(None, kind="float", unit=unit, doc=doc, rule=rule, **bounds)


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
    mu_static: float | None = _mu_i_key("1", "μs, friction coefficient τ/P at I → 0 (mu_i; b1 = √2 μs)", ge=0)
    mu_dynamic: float | None = _mu_i_key("1", "μ2, friction coefficient as I → ∞ (mu_i)", ge=0,
                                         rule="> mu_static; required with law = mu_i")
    inertial_number_ref: float | None = _mu_i_key("1", "I0 of μ(I) = μs + (μ2 − μs)/(1 + I0/I) (mu_i)", gt=0)
    grain_diameter: float | None = _mu_i_key("m", "grain diameter d in I = γ̇ d/√(P/ρs) (mu_i)", gt=0)
    grain_density: float | None = _mu_i_key("kg/m³", "intrinsic grain density ρs in I (mu_i)", gt=0)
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
    petsc_options: dict = param(kind="str_map", factory=default_petsc_options,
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

    diameter: float = param(REQUIRED, kind="float", unit="m", gt=0, doc="rod diameter")
    count: int = param(REQUIRED, kind="int", ge=1, doc="number of rods")
    density: float = param(REQUIRED, kind="float", unit="kg/m³", gt=0, doc="rod density")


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
    scene: str = param(REQUIRED, kind="str", choices=SCENES, doc="scene to run (required)")
    model: str = param("", choices=("axisymmetric", "plane_strain"),
                       doc="kinematic model (default: axisymmetric for silo, plane_strain otherwise)")
    gravity: float = param(9.81, unit="m/s²", gt=0, doc="gravitational acceleration")
    description: str = param("", doc="one-line description shown by `dolfinx-pfem cases`")
    accuracy: str = param("", doc="the case's measured error and cost, shown by `dolfinx-pfem cases` "
                                  "(docs/accuracy.md)")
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
SECTIONS: dict[str, type] = {
    "material": MaterialConfig,
    "time": TimeConfig,
    "solver": SolverConfig,
    "mesh": MeshConfig,
    "contact": ContactConfig,
    "output": OutputConfig,
}
SCENE_SECTIONS: dict[str, type] = {"silo": SiloConfig, "column": ColumnConfig, "mill": MillConfig}
CASE_KEYS = ("name", "scene", "model", "gravity", "description", "accuracy")
ALL_SECTIONS = ("case", *SECTIONS, *SCENE_SECTIONS)
DEFAULT_MODEL = {"silo": "axisymmetric", "column": "plane_strain", "mill": "plane_strain"}
#: Keys of the common sections a scene does not read, and what sets that quantity instead: given, they are an error
#: (a user setting them expects an effect).
NOT_READ_BY_SCENE = {
    "mill": (("time", "end", "its length is [mill] ramp_time plus [mill] revolutions at the full speed"),
             ("output", "markers", "the mill has no marker layers"),
             ("output", "marker_heights", "the mill has no marker layers")),
}


def keys_of(cls: type) -> dict[str, dataclasses.Field]:
    """The case-file keys of a section dataclass (its fields declared with `param`), by name."""
    return {f.name: f for f in dataclasses.fields(cls) if "kind" in f.metadata}
