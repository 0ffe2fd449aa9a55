"""Progress bar of a time loop: simulated time, Δt, node count and the scene's headline quantity.

Shown on rank 0 only (tqdm writes to stderr); the bar's total is the simulated end time in seconds,
so tqdm's rate and ETA are in simulated seconds per wall-clock second.
"""

from __future__ import annotations

import sys

from tqdm import tqdm


class Progress:
    """Context manager around tqdm; `update` moves the bar to simulated time `t`.

    Args:
        comm: MPI communicator (the bar exists on rank 0 only).
        end: simulated end time, s.
        headline: name of the scene's headline quantity shown after Δt and the node count.
    """

    def __init__(self, comm, end: float, headline: str):
        self.headline = headline
        self.bar = None
        if comm.rank == 0:
            self.bar = tqdm(total=end, unit="s", file=sys.stderr, dynamic_ncols=True, mininterval=0.5,
                            bar_format="{l_bar}{bar}| t={n:.4g}/{total:.4g} s [{elapsed}<{remaining}{postfix}]")

    def update(self, t: float, dt: float, nodes: int, headline_value: float):
        if self.bar is not None:
            self.bar.n = t
            self.bar.set_postfix_str(f"dt={dt:.2e} s, nodes={nodes}, {self.headline}={headline_value:.4g}",
                                     refresh=False)
            self.bar.refresh()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()
        return False
