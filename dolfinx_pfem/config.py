"""Case files: read a case, apply its overrides and validate it against the schema of `case_schema`.

A case file is TOML (read with the standard library's :mod:`tomllib`)::

    [case]
    scene = "silo"              # required: "silo" | "column" | "mill"
    description = "Full-scale silo discharge"

    [time]
    dt = 2e-4

    [silo]
    outlet_diameter = 0.48

Every section and key is a field of one of the frozen dataclasses of `case_schema`, whose metadata (unit,
meaning, allowed range) this module checks; `case_text` writes a case back as TOML (`case_to_toml`) and the
schema as the documentation table (`schema_markdown`, printed by ``dolfinx-pfem keys``). Callers import the
dataclasses, `case_to_toml` and `schema_markdown` from here.

Every problem raises :class:`~dolfinx_pfem.errors.ConfigError` with one line naming the
key and the value, for example::

    [silo] outlet_diameter = 5.0 m must be smaller than [silo] diameter = 4.2 m
    [material] frction: unknown key (did you mean 'friction'?)
    [time] dt = -0.001: must be > 0
    [mesh] size = "big": expected a number, got string
"""

from __future__ import annotations

import difflib
import math
import os
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Sequence

from dolfinx_pfem.case_schema import (
    ALL_SECTIONS,
    DEFAULT_MODEL,
    FILLING_KEYS,
    LAW_KEYS,
    NOT_READ_BY_SCENE,
    OPTIONAL_LAW_KEYS,
    REQUIRED,
    SCENE_SECTIONS,
    SCENES,
    SECTIONS,
    Case,
    ColumnConfig,
    ContactConfig,
    MaterialConfig,
    MeshConfig,
    MillConfig,
    OutputConfig,
    RodConfig,
    SiloConfig,
    SolverConfig,
    TimeConfig,
    default_petsc_options,
    keys_of,
)
from dolfinx_pfem.case_text import bound_text, case_to_toml, schema_markdown, toml_literal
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


# --------------------------------------------------------------------------------------
# Value checking
# --------------------------------------------------------------------------------------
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
        raise ConfigError(f"{where} = {toml_literal(value)}: expected {what}, got {_toml_type(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where} = {toml_literal(value)}: must be a finite number")
    if integer:
        if isinstance(value, float):
            if not value.is_integer():
                raise ConfigError(f"{where} = {toml_literal(value)}: expected an integer, got float")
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
            raise ConfigError(f"{where} = {toml_literal(value)}: must be {ascii_op} {bound_text(bound)}")


def _convert(section: str, key: str, value: Any, meta: dict) -> Any:
    """Check the type and simple range of one value; return it in its Python form."""
    where = f"[{section}] {key}"
    kind = meta["kind"]
    if kind in ("float", "int"):
        value = _number(where, value, integer=kind == "int")
        _check_range(where, value, meta)
    elif kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {toml_literal(value)}: expected a boolean (true or false), "
                              f"got {_toml_type(value)}")
    elif kind == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{where} = {toml_literal(value)}: expected a string, got {_toml_type(value)}")
        if meta["choices"] and value not in meta["choices"]:
            allowed = ", ".join(toml_literal(c) for c in meta["choices"])
            raise ConfigError(f"{where} = {toml_literal(value)}: must be one of "
                              f"{allowed}{_suggest(value, meta['choices'])}")
    elif kind == "float_list":
        if not isinstance(value, list):
            raise ConfigError(f"{where} = {toml_literal(value)}: expected an array of numbers, got {_toml_type(value)}")
        out = []
        for i, v in enumerate(value):
            v = _number(f"{where}[{i}]", v, integer=False)
            _check_range(f"{where}[{i}]", v, meta)
            out.append(v)
        value = tuple(out)
    elif kind == "str_map":
        if not isinstance(value, dict):
            raise ConfigError(f"{where} = {toml_literal(value)}: expected a table, got {_toml_type(value)}")
        for k, v in value.items():
            if not isinstance(v, (str, int, float, bool)):
                raise ConfigError(
                    f"{where}.{k} = {toml_literal(v)}: expected a string, number or boolean, got {_toml_type(v)}")
        value = dict(value)
    elif kind == "rods":
        if not isinstance(value, list):
            raise ConfigError(f"{where} = {toml_literal(value)}: expected an array of tables, got {_toml_type(value)}")
        rods = []
        for i, item in enumerate(value):
            if not isinstance(item, dict):
                raise ConfigError(f"{where}[{i}] = {toml_literal(item)}: expected a table, got {_toml_type(item)}")
            rods.append(_build(RodConfig, f"{section}] {key}[{i}", item))
        value = tuple(rods)
    else:  # pragma: no cover - schema error
        raise TypeError(kind)
    return value


def _build(cls: type, section: str, table: dict) -> Any:
    """Build one section dataclass from its raw table: unknown keys, types and ranges."""
    known = keys_of(cls)
    for key in table:
        if key not in known:
            raise ConfigError(f"[{section}] {key}: unknown key{_suggest(key, known)}")
    kwargs = {}
    for name, f in known.items():
        if name in table:
            kwargs[name] = _convert(section, name, table[name], f.metadata)
        elif f.default is REQUIRED:
            raise ConfigError(f"[{section}] {name}: required key is missing")
    return cls(**kwargs)


# --------------------------------------------------------------------------------------
# Cross-key rules
# --------------------------------------------------------------------------------------
def _q(section: str, key: str, value: Any, unit: str = "") -> str:
    return f"[{section}] {key} = {toml_literal(value)}" + (f" {unit}" if unit else "")


def _check_variant_keys(section: str, table: dict, selector: str, default: str, variant_keys: dict,
                        required: dict) -> None:
    """A [section] table holds the keys of its chosen variant only (the flow law, the way of filling): another
    variant's key would be silently ignored. `required[variant]` are the chosen variant's keys that must be
    given. An unknown choice is left to `_build`, which names it."""
    chosen = table.get(selector, default)
    if chosen not in variant_keys:
        return
    for other, keys in variant_keys.items():
        for key in keys:
            if other != chosen and key in table:
                raise ConfigError(f"{_q(section, key, table[key])}: not read by {_q(section, selector, chosen)} "
                                  f"(it belongs to {selector} = {toml_literal(other)})")
    for key in required.get(chosen, ()):
        if key not in table:
            raise ConfigError(f"[{section}] {key}: required key is missing ({selector} = {toml_literal(chosen)})")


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
    if section not in ALL_SECTIONS:
        raise ConfigError(f"--set {item!r}: unknown section [{section}]{_suggest(section, ALL_SECTIONS)}")
    if section in SCENE_SECTIONS and section not in raw:
        scene = raw.get("case", {}).get("scene") if isinstance(raw.get("case"), dict) else None
        if scene != section:
            raise ConfigError(f"--set {item!r}: section [{section}] does not belong to scene {toml_literal(scene)}")
    table = raw.setdefault(section, {})
    if not isinstance(table, dict):
        raise ConfigError(f"--set {item!r}: [{section}] is not a table")
    if parts[:2] == ["solver", "petsc_options"] and len(parts) > 2 and "petsc_options" not in table:
        table["petsc_options"] = default_petsc_options()  # --set adds to the default options
    for part in parts[1:-1]:
        sub = table.setdefault(part, {})
        if not isinstance(sub, dict):
            raise ConfigError(f"--set {item!r}: [{section}] {part} is not a table")
        table = sub
    table[parts[-1]] = _parse_literal(value)


def _from_raw(raw: dict, default_name: str) -> Case:
    for key, value in raw.items():
        if key not in ALL_SECTIONS:
            if isinstance(value, dict):
                raise ConfigError(f"[{key}]: unknown section{_suggest(key, ALL_SECTIONS)}")
            raise ConfigError(f"{key} = {toml_literal(value)}: unknown top-level key (put case keys under [case])")
        if not isinstance(value, dict):
            raise ConfigError(f"{key} = {toml_literal(value)}: expected a [{key}] table, got {_toml_type(value)}")

    top = dict(raw.get("case", {}))
    case_fields = keys_of(Case)
    for key in top:
        if key not in case_fields:
            raise ConfigError(f"[case] {key}: unknown key{_suggest(key, case_fields)}")
    if "scene" not in top:
        scenes = ", ".join(toml_literal(s) for s in SCENES)
        raise ConfigError(f"[case] scene: required key is missing (one of {scenes})")
    values = {k: _convert("case", k, top[k], case_fields[k].metadata) for k in top if k != "model"}
    scene = values["scene"]
    values.setdefault("name", default_name)
    if not values["name"]:
        raise ConfigError('[case] name = "": must not be empty')
    if "model" in top:
        values["model"] = _convert("case", "model", top["model"], case_fields["model"].metadata)
    else:
        values["model"] = DEFAULT_MODEL[scene]

    for other in SCENE_SECTIONS:
        if other != scene and other in raw:
            raise ConfigError(f"[{other}]: section does not belong to scene {toml_literal(scene)}")
    for section, key, instead in NOT_READ_BY_SCENE.get(scene, ()):
        if key in raw.get(section, {}):
            raise ConfigError(f"[{section}] {key} = {toml_literal(raw[section][key])}: scene {toml_literal(scene)} "
                              f"does not read it ({instead})")
    _check_variant_keys("material", raw.get("material", {}), "law", "drucker_prager", LAW_KEYS,
                        {"mu_i": [key for key in LAW_KEYS["mu_i"] if key not in OPTIONAL_LAW_KEYS]})
    if scene == "silo":
        _check_variant_keys("silo", raw.get("silo", {}), "filling", "gravity_ramp", FILLING_KEYS,
                            {"layers": ["fill_rate"]})
    sections = {name: _build(cls, name, raw.get(name, {})) for name, cls in SECTIONS.items()}
    sections[scene] = _build(SCENE_SECTIONS[scene], scene, raw.get(scene, {}))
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
