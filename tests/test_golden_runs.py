"""Golden runs: a tiny silo (filled, settled, discharged), a tiny mill and a tiny column, run serially, must write
the results stored in tests/golden/<name>/ to the last written digit (`benchmarks/same_results.py`: summary.json
without its wall-clock keys, and every table).

A refactoring or a speed-up must leave them as they are. A change meant to move a number fails here: regenerate
the stored runs with

    DOLFINX_PFEM_UPDATE_GOLDEN=1 .venv/bin/python -m pytest -p no:xdist tests/test_golden_runs.py

and say in the commit message which numbers moved and why. Serial only: one process is deterministic to the last
digit, two are not (MUMPS's parallel round-off).

The last digits also depend on the processor and its BLAS kernels (and on the BLAS thread count: tests/conftest.py
sets one). tests/golden/platform.json records the platform the runs were stored on. On another platform the
summaries are compared to :data:`OTHER_PLATFORM_RTOL` instead (round-off of this size, not a moved number;
the tables are not compared), and the stored runs should be regenerated there.
"""

import ctypes
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from dolfinx_pfem import scenes
from dolfinx_pfem.config import load_case

pytestmark = pytest.mark.serial

GOLDEN = Path(__file__).resolve().parent / "golden"
PLATFORM = GOLDEN / "platform.json"
#: Relative tolerance of a summary's numbers on another platform: measured 3e-12 (silo), 2e-11 (column) and
#: 3e-6 (mill, its volume drift) between an AVX-512 machine and the one the runs were first stored on.
OTHER_PLATFORM_RTOL = 1e-4
QUIET = ["output.fields=false", "output.figures=false"]
RUNS = {
    "silo": ("silo-quick", ["silo.diameter=1.0", "silo.fill_height=1.0", "silo.outlet_diameter=0.24",
                            "silo.outlet_edge_radius=0.01", "silo.fill_time=0.15", "silo.outlet_open_time=0.3",
                            "mesh.size=0.1", "mesh.fine_size=0.04", "time.end=0.6", "output.every=0.05"]),
    "mill": ("mill", ["mesh.size=0.008", "mesh.fine_size=0.008", "mill.ramp_time=0.1", "mill.revolutions=0.1",
                      "mill.speed_fraction=0.35", "output.every=0.02", "time.max_dt=1e-3", "mill.step_angle=1.0"]),
    "column": ("column", ["column.width=0.1", "column.height=0.1", "column.floor_friction=0.5",
                          "mesh.size=0.0125", "mesh.fine_size=0.0125", "time.max_dt=2e-3", "time.end=0.2",
                          "output.every=0.02"]),
}


@pytest.mark.parametrize("name", sorted(RUNS))
def test_golden_run_is_unchanged(name, tmp_path, same_results):
    case_name, overrides = RUNS[name]
    out = tmp_path / name
    out.mkdir()
    scenes.run(load_case(case_name, overrides + QUIET), out)
    stored = GOLDEN / name
    if os.environ.get("DOLFINX_PFEM_UPDATE_GOLDEN"):
        shutil.rmtree(stored, ignore_errors=True)
        stored.mkdir(parents=True)
        for path in [out / "summary.json", *sorted(out.glob("*.csv"))]:
            shutil.copy(path, stored / path.name)
        PLATFORM.write_text(json.dumps(platform(), indent=2) + "\n", encoding="utf-8")
    here, stored_on = platform(), json.loads(PLATFORM.read_text(encoding="utf-8"))
    if here == stored_on:
        differences = same_results.differences(stored, out)
    else:
        differences = same_results.summary_differences(json.loads((stored / "summary.json").read_text()),
                                                       json.loads((out / "summary.json").read_text()),
                                                       rtol=OTHER_PLATFORM_RTOL)
    assert not differences, (f"{name}: {len(differences)} differences, first: {differences[:5]}"
                             + ("" if here == stored_on else f" (platform {here}, stored on {stored_on})"))


def platform() -> dict:
    """The processor and the BLAS kernels NumPy runs on: what sets a run's last digits."""
    model = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), "unknown")
    core = "unknown"
    for line in Path("/proc/self/maps").read_text().splitlines():
        library = line.split()[-1]
        if "openblas" in library and library.endswith(tuple(f".so{tail}" for tail in ("", ".0", ".3"))):
            try:
                blas = ctypes.CDLL(library)
                blas.openblas_get_corename.restype = ctypes.c_char_p
                core = blas.openblas_get_corename().decode()
            except (OSError, AttributeError):
                continue
            break
    return {"cpu": model, "blas_core": core, "numpy": np.__version__}

