"""dolfinx-pfem: Particle Finite Element Method for dense granular flows on DOLFINx 0.5.2.

`load_case` and `run` (`dolfinx_pfem.api`) are the interface for scripts, serial or under ``mpirun``; importing
the package needs neither MPI nor DOLFINx.
"""

import logging

from dolfinx_pfem.api import load_case, run

__version__ = "0.1.0"
__all__ = ["load_case", "run", "__version__"]


def _not_a_compiler_line(record: logging.LogRecord) -> bool:
    """False for distutils' INFO lines: the FFCx JIT's compiler commands, which it logs on the root logger."""
    return record.levelno >= logging.WARNING or "distutils" not in record.pathname


logging.getLogger().addFilter(_not_a_compiler_line)
