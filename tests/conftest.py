"""Shared pytest setup: serial/mpi markers, collective teardown, a directory shared by all ranks.

Run serially with ``python -m pytest tests`` and in parallel with
``mpirun -n 2 python -m pytest -p no:cacheprovider -m "not serial" tests``.
"""

import gc
import os
import pathlib

# One BLAS thread per test process, set before NumPy or PETSc load OpenBLAS: the serial suite runs two processes
# on two cores, and a run's last digits depend on the BLAS thread count (tests/test_golden_runs.py).
os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ["OMP_NUM_THREADS"] = "1"

import pytest  # noqa: E402
from mpi4py import MPI  # noqa: E402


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


@pytest.fixture
def interrupted_run(monkeypatch):
    """`interrupt(case, outdir, checkpoint_after, interrupt_after) -> checkpoint time, s`: run `case` into `outdir`
    (with its case.toml, as `dolfinx-pfem run` writes it) keeping only the first checkpoint written after
    `checkpoint_after` s of simulated time, and interrupt it (a KeyboardInterrupt from the progress bar) once past
    `interrupt_after` s. The case must checkpoint at every remesh (`output.checkpoint_minutes=1e-9`)."""
    from dolfinx_pfem import checkpoint, progress, scenes
    from dolfinx_pfem.config import case_to_toml
    from dolfinx_pfem.scenes import loop

    def interrupt(case, outdir, checkpoint_after, interrupt_after):
        written = []

        def once_after(comm, outdir, case_text, payload):
            t = comm.bcast(payload["loop"]["time_s"] if comm.rank == 0 else None, root=0)
            if not written and t > checkpoint_after:
                checkpoint.write_checkpoint(comm, outdir, case_text, payload)
                written.append(t)

        def interrupt_late(self, t, dt, nodes, value):
            if t > interrupt_after:
                raise KeyboardInterrupt

        if MPI.COMM_WORLD.rank == 0:
            (outdir / "case.toml").write_text(case_to_toml(case))
        with monkeypatch.context() as patch:
            patch.setattr(loop, "write_checkpoint", once_after)
            patch.setattr(progress.Progress, "update", interrupt_late)
            with pytest.raises(KeyboardInterrupt):
                scenes.run(case, outdir)
        assert written and (outdir / checkpoint.NAME).is_file()
        return written[0]

    return interrupt


@pytest.fixture
def resumed_against_reference(tmp_path, interrupted_run, run_differences):
    """`resume(scene, overrides, checkpoint_after, interrupt_after) -> (reference summary, resumed summary, checkpoint
    time s, differences)`: the case run uninterrupted into tmp_path/reference, then interrupted (`interrupted_run`)
    and resumed in tmp_path/resumed; `differences` as `run_differences` gives them, and the checkpoint must be
    gone. Serial: one process is deterministic to the last digit."""
    from dolfinx_pfem import checkpoint, scenes
    from dolfinx_pfem.config import load_case

    def resume(scene, overrides, checkpoint_after, interrupt_after):
        reference_dir, resumed_dir = tmp_path / "reference", tmp_path / "resumed"
        reference_dir.mkdir()
        resumed_dir.mkdir()
        reference = scenes.run(load_case(scene, overrides), reference_dir)
        case = load_case(scene, [*overrides, "output.checkpoint_minutes=1e-9"])
        resumed_at = interrupted_run(case, resumed_dir, checkpoint_after, interrupt_after)
        summary = scenes.resume(load_case(resumed_dir / "case.toml"), resumed_dir)
        assert not (resumed_dir / checkpoint.NAME).exists()
        return reference, summary, resumed_at, run_differences(reference_dir, resumed_dir)

    return resume


@pytest.fixture(scope="session")
def same_results():
    """benchmarks/same_results.py as a module."""
    import importlib.util

    script = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "same_results.py"
    spec = importlib.util.spec_from_file_location("same_results", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def run_differences(same_results):
    """`differences(reference_dir, resumed_dir)`: `same_results.differences` of two run directories (summary.json
    without its wall-clock keys, every table), but for the resumed run's `resumed_from_s`."""

    def differences(reference, resumed):
        return [line for line in same_results.differences(reference, resumed)
                if not line.startswith("resumed_from_s")]

    return differences
