"""Checkpoints: what a run needs to continue after an interruption, written by rank 0 at a remesh.

A checkpoint is one pickle, ``checkpoint.pkl`` in the run directory, replaced atomically each time. It is written
right after a remesh, when the whole material state is already on rank 0 as particle data (`ParticleState`), so it
holds that state, the domain's books (`PfemDomain.books`), the time loop's state (`scenes.loop.TimeLoop`: time,
steps, the proposed Δt, the next output time, the events passed), the scene's records so far and the field
snapshots written. `dolfinx-pfem resume DIR` builds the mesh from it the way a remesh does: on the same number of
ranks the continued run takes the same steps as an uninterrupted one, on another number it continues as a run on
that many ranks would.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

from dolfinx_pfem.errors import ConfigError

NAME = "checkpoint.pkl"
#: Bumped whenever the pickled layout changes: an older checkpoint is refused, not misread.
FORMAT = 2


def write_checkpoint(comm, outdir: Path, case_text: str, payload: dict) -> None:
    """Write rank 0's `payload` with the resolved case it belongs to (collective; other ranks' payload ignored)."""
    if comm.rank == 0:
        path = Path(outdir) / NAME
        partial = path.with_name("." + NAME + ".tmp")
        with open(partial, "wb") as handle:
            pickle.dump({"format": FORMAT, "case": case_text, "payload": payload}, handle,
                        protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(partial, path)
    comm.Barrier()


def read_checkpoint(outdir: Path, case_text: str) -> dict:
    """The payload of `outdir`'s checkpoint, checked against the resolved case of the run (`case.toml`'s text).

    Raises ConfigError naming the file when there is none, it cannot be read, it is of another format or it was
    written for another case (then resuming would mix two runs).
    """
    path = Path(outdir) / NAME
    if not path.is_file():
        raise ConfigError(f"{str(path)!r}: no checkpoint (one is written at a remesh every "
                          f"[output] checkpoint_minutes of wall time)")
    try:
        with open(path, "rb") as handle:
            content = pickle.load(handle)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError) as exc:
        raise ConfigError(f"{str(path)!r}: cannot be read ({exc})") from None
    if not isinstance(content, dict) or content.get("format") != FORMAT:
        found = content.get("format") if isinstance(content, dict) else None
        raise ConfigError(f"{str(path)!r}: checkpoint format {found!r}, this version reads {FORMAT}")
    if content["case"] != case_text:
        raise ConfigError(f"{str(path)!r}: written for another case than {str(Path(outdir) / 'case.toml')!r}")
    return content["payload"]


def remove_checkpoint(comm, outdir: Path) -> None:
    """Remove the checkpoint of a finished run (rank 0; collective)."""
    if comm.rank == 0:
        (Path(outdir) / NAME).unlink(missing_ok=True)
    comm.Barrier()
