"""A case as text: the resolved case as TOML, the schema as a Markdown table, values as TOML literals.

`case_to_toml` writes every default filled in (the ``case.toml`` of a run, read again by ``resume``);
`schema_markdown` is the table ``dolfinx-pfem keys`` prints and docs/keys.md holds (tests/test_docs.py);
`toml_literal` and `bound_text` write values and range bounds the same way in both and in the loader's messages.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from dolfinx_pfem.case_schema import (
    CASE_KEYS,
    FILLING_KEYS,
    LAW_KEYS,
    NOT_READ_BY_SCENE,
    REQUIRED,
    SCENE_SECTIONS,
    SECTIONS,
    Case,
    RodConfig,
    keys_of,
)


def toml_literal(value: Any) -> str:
    """A value as it is written in TOML (messages, the schema table's defaults)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_literal(v)}" for k, v in value.items()) + "}"
    return str(value)


def bound_text(bound: float) -> str:
    """A range bound as the schema table and the messages write it: an integer without a point, else 6 digits."""
    return str(int(bound)) if float(bound).is_integer() else f"{bound:.6g}"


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
    out: dict[str, Any] = {"case": {k: getattr(case, k) for k in CASE_KEYS}}
    for name in (*SECTIONS, *SCENE_SECTIONS):
        sec = getattr(case, name)
        if sec is not None:
            out[name] = _plain(sec)
    for section, key, _ in NOT_READ_BY_SCENE.get(case.scene, ()):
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
    if f.default is REQUIRED:
        return "required"
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        value = f.default_factory()  # type: ignore[misc]
        return "`[]`" if value == () else f"`{toml_literal(value)}`"
    if f.default is None:
        return "absent"
    if f.name == "name" and f.default == "":
        return "file stem"
    if f.name == "model" and f.default == "":
        return "by scene"
    return f"`{toml_literal(f.default)}`"


def _fmt_rule(meta: dict) -> str:
    parts = []
    for op, key in ((">", "gt"), ("≥", "ge"), ("<", "lt"), ("≤", "le")):
        if meta[key] is not None:
            parts.append(f"{op} {bound_text(meta[key])}")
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
        for f in keys_of(cls).values():
            m = f.metadata
            doc = m["doc"].replace("|", "\\|")
            rows.append(f"| `[{section}]` | `{f.name}` | {_KIND_NAMES[m['kind']]} | {_fmt_default(f)} | "
                        f"{m['unit'] or ''} | {_fmt_rule(m)} | {doc} |")

    add("case", Case)
    for name, cls in SECTIONS.items():
        add(name, cls)
    for name, cls in SCENE_SECTIONS.items():
        add(name, cls)
    add("mill] rods[i", RodConfig)
    return "\n".join(rows) + "\n"
