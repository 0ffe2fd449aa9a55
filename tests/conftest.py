"""Shared pytest setup: serial/mpi markers, collective teardown, a directory shared by all ranks.

Run serially with ``python -m pytest tests`` and in parallel with
``mpirun -n 2 python -m pytest -p no:cacheprovider -m "not serial" tests``.
"""

import gc
import pathlib

import pytest
from mpi4py import MPI


def pytest_configure(config):
    config.addinivalue_line("markers", "serial: only meaningful on one rank (skipped when MPI size > 1)")
    config.addinivalue_line("markers", "mpi: collective test, meant to run under mpirun too")


def pytest_runtest_setup(item):
    if item.get_closest_marker("serial") and MPI.COMM_WORLD.size > 1:
        pytest.skip("serial-only test")


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item, nextitem):
    gc.collect()  # PETSc/DOLFINx destructors are collective: run them on all ranks together
    MPI.COMM_WORLD.Barrier()


@pytest.fixture
def comm():
    return MPI.COMM_WORLD


@pytest.fixture
def shared_tmp(tmp_path):
    """One directory for all ranks (pytest's tmp_path differs per process; VTK/XDMF writes are collective)."""
    comm = MPI.COMM_WORLD
    return pathlib.Path(comm.bcast(str(tmp_path) if comm.rank == 0 else None, root=0))
