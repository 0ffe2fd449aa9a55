# dolfinx-pfem: `make demo`, `make test`.  Everything runs in .venv (Debian python with
# system site-packages), made and kept up to date by scripts/setup (cheap when nothing changed).

SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
VENV := .venv
VPY := $(VENV)/bin/python
NP ?= 2
MPIRUN ?= mpirun

# FFCx/DOLFINx JIT cache inside the project (shared by serial and MPI runs).
export XDG_CACHE_HOME := $(CURDIR)/.cache
# PETSC_DIR selects which dolfinx (real/complex) Debian imports: never inherit one.
unexport PETSC_DIR

MPI_ENV := OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
# More ranks than cores needs --oversubscribe with OpenMPI.
OVERSUBSCRIBE := $(shell [ "$(NP)" -gt "$$(nproc)" ] && echo --oversubscribe)

.PHONY: all setup demo test test-serial test-mpi clean distclean

all: test

setup:
	@bash scripts/setup

demo: setup
	$(VENV)/bin/dolfinx-pfem run silo-quick --out results/silo-quick

test: setup
	@$(MAKE) --no-print-directory test-serial
	@$(MAKE) --no-print-directory test-mpi

# The serial run spreads its tests over $(NP) processes (pytest-xdist); each is an MPI singleton.
test-serial:
	$(VPY) -m pytest -q --color=no -n $(NP) tests

# tests/test_environment.py holds an MPI-collective test, so "no tests collected" (exit 5)
# cannot happen legitimately here and is treated as a failure like any other.
test-mpi:
	$(MPI_ENV) $(MPIRUN) -n $(NP) $(OVERSUBSCRIBE) $(VPY) -m pytest -q --color=no -p no:cacheprovider -m "not serial" tests

clean:
	rm -rf .pytest_cache results
	find . -name __pycache__ -type d -prune -not -path './.venv/*' -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV) .cache *.egg-info
