"""Scene drivers: each module exposes `run(case, outdir, checkpoint=None) -> summary dict` and may expose
`validate(case)`. Every scene steps through `scenes.loop.TimeLoop`, giving it a `scenes.loop.Scene` (its outputs,
events, per-step measurements, stops), so every scene writes checkpoints and `resume` continues any of them.

The CLI and the tests call the same two functions, so a test on a tiny case exercises exactly
what a user runs (the scikit-fem pattern).
"""

from __future__ import annotations

import importlib
from pathlib import Path

from dolfinx_pfem.errors import ConfigError

#: scene name -> driver module; scenes named in the case schema but absent here are not built yet.
DRIVERS = {"silo": "dolfinx_pfem.scenes.silo.driver", "column": "dolfinx_pfem.scenes.column.driver",
           "mill": "dolfinx_pfem.scenes.mill.driver"}


def _driver(case):
    if case.scene not in DRIVERS:
        raise ConfigError(f"[case] scene = {case.scene!r}: this scene is not available yet "
                          f"(available: {', '.join(sorted(DRIVERS))})")
    return importlib.import_module(DRIVERS[case.scene])


def validate(case) -> None:
    """Raise ConfigError for values the scene cannot honour (before any output is written)."""
    check = getattr(_driver(case), "validate", None)
    if check is not None:
        check(case)


def run(case, outdir: Path) -> dict:
    """Run the case's scene into `outdir`; returns its summary."""
    return _driver(case).run(case, Path(outdir))


def resume(case, outdir: Path) -> dict:
    """Continue the interrupted run in `outdir` (whose case.toml is `case`) from its checkpoint.

    Raises ConfigError when there is no usable checkpoint for this case (nothing is changed then).
    """
    from mpi4py import MPI

    from dolfinx_pfem.scenes.loop import read_resume_checkpoint

    driver = _driver(case)
    return driver.run(case, Path(outdir), checkpoint=read_resume_checkpoint(MPI.COMM_WORLD, case, Path(outdir)))
