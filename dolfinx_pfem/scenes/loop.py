"""The time loop every scene runs: Δt towards the stops, outputs, events, remeshes, checkpoints, resume, stops.

A scene supplies its tools, domain and measurements as a `Scene` (what it records at an output time, does at
an event, measures after every step, and when it must stop); `TimeLoop.run` owns the rest, step by step:

1. the step taken is the controller's proposal (`time_control.TimeControl.next_dt`) or less, towards the next stop:
   the nearest of the next output time (every `[output] every` s), the end and the `Event` times not yet passed.
   `time_control.step_towards` takes the rest to the stop when it fits and half of it when it is less than two
   proposals, so no step falls far below the proposal (tests/test_loop.py); a failed step is halved
   (`time_control.advance`);
2. the scene measures the step, then records its outputs when the step reached an output time, an output event
   or the end (once, however many of them it reached), then acts at the events it reached;
3. the domain remeshes when due; a checkpoint is written right after a remesh every `[output]
   checkpoint_minutes` of wall time (`checkpoint`), from which `TimeLoop` with `checkpoint=` continues;
4. the run stops at the end, or as soon as the scene's `stop_reason` holds: asked after the outputs (a rest test
   on the recorded rows stops before a remesh) and again after the remesh (material leaves through a sink there);
5. on SIGTERM or SIGINT (`StopSignals`) it finishes the steps up to the next remesh (at most `[mesh] remesh_every`),
   writes a checkpoint there and stops: the scene writes its summary so far, and `finish` raises
   `errors.Interrupted`, whose exit status is 128 + the signal's number (tests/test_loop.py,
   tests/test_column_scene.py). Stopping at a remesh of the uninterrupted run, rather than remeshing at once, lets
   `resume` continue it to the last digit.

The controller's next proposal follows the step taken when that was cut short by a failure, else the previous
proposal: output times clip the step taken, never the proposal.
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from mpi4py import MPI

from dolfinx_pfem.checkpoint import read_checkpoint, remove_checkpoint, write_checkpoint
from dolfinx_pfem.config import Case, case_to_toml
from dolfinx_pfem.errors import ConfigError, Interrupted
from dolfinx_pfem.io import FieldWriter, TableWriter, remove_snapshots_except
from dolfinx_pfem.pfem import PfemDomain
from dolfinx_pfem.progress import Progress
from dolfinx_pfem.time_control import TimeControl, advance, step_towards

#: A step that ends within this relative shortfall of a stop (an output or event time) has reached it: the step
#: towards a stop is its rest, so it lands there but for round-off.
ARRIVAL = 1e-9
#: The run has reached its end within this relative shortfall of it.
END_ARRIVAL = 1e-12
#: An output time less than this fraction of the proposed step after an event is recorded at the event.
OUTPUT_JOIN = 0.5


def time_control(case: Case, max_dt: float | None = None) -> TimeControl:
    """The case's `[time]` Δt controller, with a scene's own largest step `max_dt` (s) in place of `[time] max_dt`."""
    t = case.time
    return TimeControl(dt=t.dt, min_dt=t.min_dt, max_dt=t.max_dt if max_dt is None else max_dt,
                       adaptive=t.adaptive, travel_limit=t.travel_limit)


def reached(t: float, stop: float) -> bool:
    """Has time `t` (s) reached `stop` (s), up to the round-off of landing there (`ARRIVAL`)?"""
    return t >= stop * (1.0 - ARRIVAL)


@dataclass(frozen=True)
class Event:
    """A time the steps land on, s, at which the scene acts (`Scene.at_event`) once. An `output` event is also an
    output time: the scene records there (`Scene.record`, before acting) with the step's contact reactions."""

    name: str
    time: float
    output: bool = False


class Scene:
    """What a scene gives the loop. `record` and `state` are required; the other hooks default to nothing."""

    #: label of the progress bar's headline quantity (`headline_value`)
    headline = ""
    #: `after_step` reads the contact reactions of every step (else they are kept for output steps only)
    reactions_every_step = False

    def before_step(self, t: float, dt: float) -> None:
        """Prepare the step from `t` over the planned `dt`, s (a load ramped in time)."""

    def after_step(self, t: float, dt: float) -> None:
        """Measure the step of `dt` just taken, ending at `t`, s."""

    def record(self, t: float, dt: float) -> None:
        """Write the outputs at output time `t` (the step that reached it took `dt`), s."""
        raise NotImplementedError

    def at_event(self, event: Event, t: float) -> None:
        """Act at `event`, reached at `t`, s."""

    def stop_reason(self) -> str | None:
        """Why the run must stop now, in words for the summary, or None."""
        return None

    def headline_value(self) -> float:
        """The progress bar's headline quantity now."""
        return 0.0

    def state(self) -> dict:
        """What a checkpoint keeps of the scene: rank 0's is written, and every rank gets it back as `TimeLoop.scene`
        on resume."""
        raise NotImplementedError


class StopSignals:
    """SIGTERM and SIGINT (Ctrl-C) while the loop runs: the first is `received` (its number) and the loop stops at
    the next remesh with a checkpoint, a second raises KeyboardInterrupt at once. Outside the main thread (where
    Python cannot catch signals) nothing is caught."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self):
        self.received = 0
        self.previous = {}

    def _receive(self, number, frame):
        if self.received:
            raise KeyboardInterrupt
        self.received = number

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = {number: signal.signal(number, self._receive) for number in self.SIGNALS}
        return self

    def __exit__(self, *exc):
        for number, handler in self.previous.items():
            signal.signal(number, handler)
        return False


def read_resume_checkpoint(comm, case: Case, outdir: Path) -> dict | None:
    """Rank 0's checkpoint payload of the run in `outdir` (None elsewhere; collective); raises ConfigError on every
    rank when there is no usable checkpoint for `case`."""
    error, payload = None, None
    if comm.rank == 0:
        try:
            payload = read_checkpoint(outdir, case_to_toml(case))
        except ConfigError as exc:
            error = exc
    error = comm.bcast(error, root=0)
    if error is not None:
        raise error
    return payload


class TimeLoop:
    """The loop's state (time, steps, the proposed Δt, the next output time, the events passed) and its files.

    Args:
        case: the resolved case (`[time]` dt and min_dt, `[output]` every, fields and checkpoint_minutes).
        outdir: the run directory.
        end: simulated end time, s.
        control: the Δt controller.
        checkpoint: rank 0's checkpoint payload to continue from (`read_resume_checkpoint`), or None to start.
    """

    def __init__(self, case: Case, outdir: Path, end: float, control: TimeControl, checkpoint: dict | None = None):
        self.comm = MPI.COMM_WORLD
        self.clock = time.perf_counter()
        self.case, self.outdir, self.end, self.control = case, Path(outdir), end, control
        comm = self.comm
        self.resumed = comm.bcast(checkpoint is not None, root=0)
        saved = comm.bcast({key: checkpoint[key] for key in ("loop", "scene")} if self.resumed and comm.rank == 0
                           else None, root=0)
        self.books = checkpoint["books"] if self.resumed and comm.rank == 0 else None
        self.snapshots = checkpoint["fields"] if self.resumed and comm.rank == 0 else None
        loop = saved["loop"] if self.resumed else {
            "time_s": 0.0, "steps": 0, "proposed_dt_s": case.time.dt, "next_output_s": case.output.every,
            "events_passed": [], "wall_time_s": 0.0, "resumed_from_s": []}
        self.t, self.steps = loop["time_s"], loop["steps"]
        self.proposed, self.next_output = loop["proposed_dt_s"], loop["next_output_s"]
        self.passed = set(loop["events_passed"])
        self.earlier_wall_time = loop["wall_time_s"]
        self.resumed_from = loop["resumed_from_s"] + ([self.t] if self.resumed else [])
        #: the scene's `state` at the checkpoint (every rank), or None when starting
        self.scene = saved["scene"] if self.resumed else None
        self.fields: FieldWriter | None = None
        self.tables: list[TableWriter] = []
        self.signal = 0                 # the stop signal's number once one is received on any rank
        self.interruption = ""          # why a stop signal ended the run, once it did

    # ------------------------------------------------------------------------------------------- files
    def table(self, name: str, columns: list[str]) -> TableWriter:
        """The CSV table `name` of the run directory; a resumed run's keeps the rows up to the checkpoint."""
        table = TableWriter(self.comm, self.outdir / name, columns, self.resumed_from[-1] if self.resumed else None)
        self.tables.append(table)
        return table

    def field_writer(self) -> FieldWriter | None:
        """The VTK field series (None when `[output] fields` is off); a resumed run drops the snapshots written
        after the checkpoint and continues the series as a new segment."""
        if not self.case.output.fields:
            return None
        if self.resumed and self.comm.rank == 0:
            remove_snapshots_except(self.outdir, self.snapshots)
        self.comm.Barrier()
        self.fields = FieldWriter(self.comm, self.outdir, self.snapshots, len(self.resumed_from))
        return self.fields

    def resumed_domain(self, build_step: Callable, settings, axisymmetric: bool = False) -> PfemDomain:
        """The domain at the checkpoint (collective)."""
        return PfemDomain.resume(self.comm, self.books, build_step, settings, axisymmetric=axisymmetric)

    def wall_time(self) -> float:
        """Wall-clock seconds of the run so far, the interrupted segments' included."""
        return self.earlier_wall_time + time.perf_counter() - self.clock

    def finish(self) -> None:
        """The run's summary is written: remove its checkpoint (collective). When a stop signal ended the run (not
        one that came as it reached its end), keep it and raise `errors.Interrupted` instead, on every rank."""
        if self.interruption:
            raise Interrupted(self.interruption, self.signal)
        remove_checkpoint(self.comm, self.outdir)

    def close(self) -> None:
        if self.fields:
            self.fields.close()
        for table in self.tables:
            table.close()

    # ------------------------------------------------------------------------------------------- the loop
    def at_end(self, t: float) -> bool:
        """Has time `t` (s) reached the end?"""
        return t >= self.end * (1.0 - END_ARRIVAL)

    def run(self, domain: PfemDomain, scene: Scene, events: tuple[Event, ...] = ()) -> str | None:
        """Step `domain` from the loop's time to the end (closing the files whatever happens); returns the scene's
        stop reason or the stop signal's (`StopSignals`), or None when the end was reached."""
        interval = 60.0 * self.case.output.checkpoint_minutes
        last_checkpoint = time.perf_counter()
        try:
            with StopSignals() as signals, Progress(self.comm, self.end, headline=scene.headline) as progress:
                while not self.at_end(self.t):
                    dt, clipped, reason = self._step(domain, scene, events)
                    if reason is not None:
                        return reason
                    remeshed = domain.due()
                    if remeshed:
                        domain.remesh()
                    progress.update(self.t, dt, domain.step.node_count(), scene.headline_value())
                    reason = scene.stop_reason()
                    if reason is not None:
                        return reason
                    self.proposed = self.control.next_dt(domain.step, dt if dt < clipped else self.proposed)
                    # Every rank stops after the same step, whichever saw the signal first.
                    self.signal = self.comm.allreduce(signals.received, op=MPI.MAX)
                    if remeshed and interval > 0 and (self.signal or
                                                      time.perf_counter() - last_checkpoint >= interval):
                        self._save(domain, scene)
                        last_checkpoint = time.perf_counter()
                    if self.signal and (remeshed or interval == 0):
                        return self._interruption(checkpointed=interval > 0)
            return None
        finally:
            self.close()

    def _step(self, domain: PfemDomain, scene: Scene, events: tuple[Event, ...]) -> tuple[float, float, str | None]:
        """One step towards the next stop, and the scene's measurements, outputs and events after it: (the Δt
        taken, the Δt planned, s, the scene's stop reason or None)."""
        t = self.t
        stop = min([self.next_output, self.end] + [e.time for e in events if t < e.time])
        clipped = step_towards(self.proposed, t, stop, self.case.time.min_dt)
        reaching = [e for e in events if e.name not in self.passed and reached(t + clipped, e.time)]
        output_step = reached(t + clipped, min(self.next_output, self.end)) or any(e.output for e in reaching) \
            or self._output_joins_event(reaching, t + clipped)
        scene.before_step(t, clipped)
        dt = advance(domain.step, clipped, self.control, t, store_reactions=output_step or scene.reactions_every_step)
        self.t, self.steps = t + dt, self.steps + 1
        domain.step_taken()
        return dt, clipped, self._outputs(scene, [e for e in reaching if reached(self.t, e.time)], dt)

    def _interruption(self, checkpointed: bool) -> str:
        """The stop signal's reason, in words for the summary (kept for `finish`)."""
        name = signal.Signals(self.signal).name
        self.interruption = (f"signal {name} at t = {self.t:.6g} s: checkpoint written, `dolfinx-pfem resume "
                             f"{self.outdir}` continues the run" if checkpointed else
                             f"signal {name} at t = {self.t:.6g} s: no checkpoint ([output] checkpoint_minutes = 0), "
                             "the run cannot be resumed")
        return self.interruption

    def _outputs(self, scene: Scene, arrived: list[Event], dt: float) -> str | None:
        """The scene's measurements, outputs and events after the step of `dt` ending at `self.t`; its stop reason."""
        t = self.t
        scene.after_step(t, dt)
        joined = self._output_joins_event(arrived, t)
        if any(e.output for e in arrived) or reached(t, self.next_output) or self.at_end(t) or joined:
            scene.record(t, dt)
        for event in arrived:
            self.passed.add(event.name)
            scene.at_event(event, t)
        if reached(t, self.next_output) or joined:
            self.next_output += self.case.output.every
        return scene.stop_reason()

    def _output_joins_event(self, arrived: list[Event], t: float) -> bool:
        """Is the next output time so close after the events `arrived` at `t` (s), within `OUTPUT_JOIN` of the
        proposal, that it is recorded there instead? Stepping on to it would be a sliver step (tests/test_loop.py)."""
        return bool(arrived) and not reached(t, self.next_output) and \
            self.next_output - t < OUTPUT_JOIN * self.proposed

    def _save(self, domain: PfemDomain, scene: Scene) -> None:
        """Checkpoint the run right after a remesh (collective)."""
        books = domain.books()
        scene_state = scene.state()
        loop = {"time_s": self.t, "steps": self.steps, "proposed_dt_s": self.proposed,
                "next_output_s": self.next_output, "events_passed": sorted(self.passed),
                "resumed_from_s": self.resumed_from, "wall_time_s": self.wall_time()}
        write_checkpoint(self.comm, self.outdir, case_to_toml(self.case),
                         {"books": books, "loop": loop, "scene": scene_state,
                          "fields": self.fields.snapshots if self.fields else {}} if self.comm.rank == 0 else None)
