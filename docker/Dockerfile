# dolfinx-pfem on a fresh Debian 12: the same scripts/setup as any other machine.
#   docker build -f docker/Dockerfile -t dolfinx-pfem .
#   docker run --rm -v "$PWD/results:/app/results" dolfinx-pfem dolfinx-pfem run silo
#   docker run --rm dolfinx-pfem make test
FROM debian:bookworm

ENV DEBIAN_FRONTEND=noninteractive \
    LANG=C.UTF-8 \
    OMPI_ALLOW_RUN_AS_ROOT=1 \
    OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    OPENBLAS_NUM_THREADS=1 \
    OMP_NUM_THREADS=1 \
    XDG_CACHE_HOME=/app/.cache \
    PYVISTA_OFF_SCREEN=true

WORKDIR /app
# Copy the project piece by piece (not `COPY . .`): a host .venv, .cache or results/ in the
# build context must never end up in the image. Setup inputs first, so that editing cases or
# tests does not redo apt/pip.
COPY pyproject.toml Makefile /app/
COPY scripts/ /app/scripts/
COPY dolfinx_pfem/ /app/dolfinx_pfem/
RUN bash scripts/setup \
    && rm -rf /var/lib/apt/lists/* /root/.cache/pip
COPY .ci/ /app/.ci/
COPY benchmarks/ /app/benchmarks/
COPY examples/ /app/examples/
COPY tests/ /app/tests/

ENV PATH=/app/.venv/bin:$PATH
CMD ["dolfinx-pfem", "cases"]
