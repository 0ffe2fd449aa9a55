"""The Python interface: `load_case` and `run`, what ``dolfinx-pfem run`` itself calls, for scripts run serially or
under ``mpirun`` (every rank calls both with the same arguments)::

    import dolfinx_pfem

    case = dolfinx_pfem.load_case("silo-quick", mesh__size=0.08, material={"friction": 0.85})
    summary = dolfinx_pfem.run(case, "results/silo-friction-0.85")
    print(summary["mass_flow_rate_kg_s"])

Only `run` imports MPI and DOLFINx, so `load_case` checks a case anywhere, as ``dolfinx-pfem check`` does.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Sequence

from dolfinx_pfem import config
from dolfinx_pfem.errors import ConfigError

__all__ = ["load_case", "run", "resume", "run_directory", "override_strings"]


def _literal(value: Any, where: str) -> str:
    """`value` (numpy scalars included) as an inline TOML literal, for a ``section.key=value`` override."""
    if hasattr(value, "dtype") and hasattr(value, "item"):
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else
                                                         ("inf" if value > 0 else "-inf"))
    if isinstance(value, (str, os.PathLike)):
        return json.dumps(os.fspath(value))   # a JSON string is a TOML basic string
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_literal(v, f'{where}.{k}')}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_literal(v, f"{where}[{i}]") for i, v in enumerate(value)) + "]"
    raise ConfigError(f"{where} = {value!r}: expected a number, boolean, string, list or table, got "
                      f"{type(value).__name__}")


def override_strings(settings: Mapping[str, Any]) -> list[str]:
    """``section.key=value`` overrides (the CLI's ``--set``) of keyword settings: ``mesh__size=0.08`` or
    ``mesh={"size": 0.08}`` both give ``mesh.size=0.08``; a table value for a key that is itself a table
    (``solver={"petsc_options": {"ksp_type": "cg"}}``) sets its entries one by one."""
    out = []

    def walk(path: list[str], value: Any) -> None:
        if isinstance(value, Mapping) and (len(path) < 2 or path[:2] == ["solver", "petsc_options"]):
            for key, item in value.items():
                walk([*path, str(key)], item)
        elif len(path) < 2:
            raise ConfigError(f"{'.'.join(path)} = {value!r}: expected section__key=value or section={{key: value}}")
        else:
            out.append(f"{'.'.join(path)}={_literal(value, '.'.join(path))}")

    for name, value in settings.items():
        walk(name.split("__"), value)
    return out


def load_case(name_or_path: str | os.PathLike, overrides: Sequence[str] = (), /, **settings: Any) -> config.Case:
    """Read, override and validate a case: a built-in name (``dolfinx-pfem cases``) or a path to a ``.toml`` file.

    `overrides` are ``"section.key=value"`` strings as ``--set`` takes them; `settings` are keyword overrides,
    ``section__key=value`` or ``section={key: value, ...}``, applied after them. Raises `errors.ConfigError`, with
    the message ``dolfinx-pfem`` prints, for an unknown key or a bad value.
    """
    if isinstance(overrides, str):
        overrides = [overrides]
    return config.load_case(name_or_path, [*overrides, *override_strings(settings)])


def run_directory(case: config.Case, out: str | os.PathLike | None = None) -> Path:
    """Where `run` writes: `out`, by default ``results/<case name>``."""
    return Path(out) if out is not None else Path("results") / case.name


def _prepare(comm, case: config.Case, outdir: Path) -> bool:
    """Create `outdir` with the resolved ``case.toml`` (collective); True when this call created it."""
    created, error = False, None
    if comm.rank == 0:
        created = not outdir.exists()
        try:
            outdir.mkdir(parents=True, exist_ok=True)
            tmp = outdir / ".case.toml.tmp"
            tmp.write_text(config.case_to_toml(case), encoding="utf-8")
            tmp.replace(outdir / "case.toml")
        except OSError as exc:
            if created:
                shutil.rmtree(outdir, ignore_errors=True)
            error = f"--out {str(outdir)!r}: cannot write ({exc.strerror or exc})"
    error = comm.bcast(error, root=0)
    if error is not None:
        raise ConfigError(error)
    comm.Barrier()
    return created


def run(case: config.Case | str | os.PathLike, out: str | os.PathLike | None = None) -> dict:
    """Run `case` (a loaded case, or a name or path loaded as it is) into the directory `out` (default
    ``results/<case name>``), as ``dolfinx-pfem run`` does: the resolved ``case.toml``, tables, fields, figures and
    ``summary.json``; returns the summary. Collective: under ``mpirun`` every rank calls it and gets rank 0's
    summary, the one written.

    Raises `errors.ConfigError` before writing anything for values the scene cannot honour (a directory this call
    created is removed again), `errors.SimulationError` when the run fails numerically (what was written is kept)
    and `errors.Interrupted` when SIGTERM or SIGINT stopped it (a checkpoint to resume from is kept).
    """
    if not isinstance(case, config.Case):
        case = load_case(case)
    outdir = run_directory(case, out)
    if outdir.exists() and not outdir.is_dir():
        raise ConfigError(f"--out {str(outdir)!r}: exists and is not a directory")
    from mpi4py import MPI  # lazily: loading and checking a case needs neither MPI nor DOLFINx

    from dolfinx_pfem import scenes

    comm = MPI.COMM_WORLD
    scenes.validate(case)
    created = _prepare(comm, case, outdir)
    try:
        summary = scenes.run(case, outdir)
    except ConfigError:
        # Bad input discovered by the scene: the results would be meaningless; leave nothing behind.
        if comm.rank == 0 and created:
            shutil.rmtree(outdir, ignore_errors=True)
        raise
    return comm.bcast(summary, root=0)


def resume(out: str | os.PathLike) -> dict:
    """Continue the interrupted run in the directory `out` from its checkpoint with its ``case.toml``, as
    ``dolfinx-pfem resume`` does, on any number of ranks; returns the summary (collective, as `run`).

    Raises `errors.ConfigError` when `out` is not a run directory or holds no usable checkpoint.
    """
    outdir = Path(out)
    if not (outdir / "case.toml").is_file():
        raise ConfigError(f"{str(outdir)!r}: not a run directory (no case.toml)")
    case = config.load_case(outdir / "case.toml")
    from mpi4py import MPI

    from dolfinx_pfem import scenes

    scenes.validate(case)
    return MPI.COMM_WORLD.bcast(scenes.resume(case, outdir), root=0)
