"""The scripts in examples/ on their `--tiny` settings, in this process, and one of them as a user starts it
(measured serially: silo 10 s, mill 9 s, column 6 s). The column's, which reads every rank's pieces of the
fields back, also runs on every rank under `mpirun -n 2`; the sweeps run serially only, to keep the MPI suite
short (both ran under `mpirun -n 2` when they were written)."""

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]


def example(name: str):
    """examples/<name>.py as a module."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(name: str, outdir: Path):
    return example(name).main(["--tiny", "--out", str(outdir)])


@pytest.mark.serial
def test_silo_outlet_sweep(shared_tmp):
    """The tiny silo's flow rate, fitted from its time series, grows with the outlet (measured 0.032 and 0.097 m³/s
    for 0.24 and 0.32 m; the tiny runs are still accelerating, so Beverloo's band is not checked)."""
    result = _run("silo_outlet_sweep", shared_tmp)
    low, high = result["rates_m3_s"]
    assert 0.0 < low < high
    assert math.isfinite(result["exponent"])
    assert all(band[0] < band[1] for band in result["beverloo_m3_s"])
    assert (shared_tmp / "flow_rate_vs_outlet.png").is_file()


@pytest.mark.serial
def test_mill_speed_sweep(shared_tmp):
    """A faster drum draws more power (measured 13.8 and 35.1 W at 0.35 and 0.65 of the critical speed)."""
    slow, fast = _run("mill_speed_sweep", shared_tmp)
    assert 0.0 < slow["mean_power_w"] < fast["mean_power_w"]
    assert slow["speed_rpm"] < fast["speed_rpm"]
    for name in ("power_vs_speed.csv", "power_vs_speed.png"):
        assert (shared_tmp / name).is_file(), name


@pytest.mark.mpi
def test_column_fields_read_back(shared_tmp):
    """The last field snapshot, every rank's piece merged, holds the run's nodes and its runout."""
    result = _run("column_fields", shared_tmp)
    if MPI.COMM_WORLD.rank == 0:
        assert result["runout_fields_m"] == pytest.approx(result["runout_m"], rel=1e-9)
        assert result["nodes"] == result["summary_nodes"]
        assert [t for t, _ in result["speeds"]] == pytest.approx([0.0, 0.05, 0.1, 0.15])
        assert (shared_tmp / "deposit_pressure_field.png").is_file()
    else:
        assert result is None


@pytest.mark.serial
def test_an_example_runs_as_a_script(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "column_fields.py"), "--tiny", "--out", "run"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "runout from the fields" in proc.stdout and (tmp_path / "run" / "summary.json").is_file()
