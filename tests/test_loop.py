"""The scenes' time loop on a stand-in step (no mesh): the steps towards the stops, the outputs, events and stops.

`TimeLoop` only asks its domain's step to solve and commit a Δt, so a step that always succeeds (or fails on
demand) shows exactly which steps the loop takes and when it calls the scene.
"""

import os
import signal
from types import SimpleNamespace

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem.config import load_case
from dolfinx_pfem.errors import Interrupted
from dolfinx_pfem.scenes.loop import Event, Scene, TimeLoop, time_control

pytestmark = pytest.mark.serial


class StandInStep:
    """Solves any Δt except those listed in `fails` (once each); keeps the Δt of every committed step and whether
    its reactions were stored. One resting triangle of unit size: the adaptive controller's travel limit never
    binds, so it proposes 1.25 times the last accepted Δt, up to max_dt."""

    comm = MPI.COMM_SELF
    cell_nodes = np.array([[0, 1, 2]])

    def __init__(self, fails=()):
        self.fails, self.planned, self.committed, self.reactions = list(fails), [], [], []

    def nodal_velocity(self):
        return np.zeros((3, 2))

    def cell_size(self):
        return np.ones(1)

    def solve(self, dt):
        self.planned.append(dt)
        if self.fails and dt == pytest.approx(self.fails[0]):
            self.fails.pop(0)
            return SimpleNamespace(ok=False, reason="stand-in failure")
        return SimpleNamespace(ok=True, reason="")

    def commit(self, store_reactions=False):
        self.committed.append(self.planned[-1])
        self.reactions.append(store_reactions)

    def node_count(self):
        return 0


class StandInDomain:
    def __init__(self, step, remesh_every=0):
        self.step, self.every, self.since, self.remeshes = step, remesh_every, 0, 0

    def step_taken(self):
        self.since += 1

    def due(self):
        return bool(self.every) and self.since >= self.every

    def remesh(self):
        self.since, self.remeshes = 0, self.remeshes + 1


class Recorder(Scene):
    """Keeps the times of its outputs and events; stops once `stop_after` outputs are recorded."""

    def state(self):
        return {"outputs": self.outputs}

    def __init__(self, stop_after=None):
        self.outputs, self.events, self.stop_after = [], [], stop_after

    def record(self, t, dt):
        self.outputs.append(t)

    def at_event(self, event, t):
        self.events.append((event.name, t))

    def stop_reason(self):
        if self.stop_after is not None and len(self.outputs) >= self.stop_after:
            return f"{self.stop_after} outputs"
        return None


def _loop(tmp_path, end, dt=3e-3, every=0.01, adaptive=False, max_dt=None):
    case = load_case("column", [f"time.dt={dt}", f"time.max_dt={max_dt or dt}",
                                f"time.adaptive={str(adaptive).lower()}", f"output.every={every}",
                                "output.fields=false"])
    return TimeLoop(case, tmp_path, end, time_control(case))


def test_no_sliver_step_towards_the_output_times(tmp_path):
    """Δt 3 ms, outputs every 10 ms: 3, 3, then the 4 ms left halved to 2 + 2 (not 3 + 1), in every interval; each
    output time is reached, recorded once, with the reactions of its step kept."""
    loop = _loop(tmp_path, end=0.03)
    step = StandInStep()
    scene = Recorder()
    assert loop.run(StandInDomain(step), scene) is None
    assert step.committed == pytest.approx([3e-3, 3e-3, 2e-3, 2e-3] * 3)
    assert scene.outputs == pytest.approx([0.01, 0.02, 0.03], abs=1e-15)
    assert step.reactions == [False, False, False, True] * 3
    assert (loop.steps, loop.t) == (12, pytest.approx(0.03, abs=1e-15))


def test_an_output_event_is_recorded_once_and_a_plain_event_is_a_stop(tmp_path):
    """A gate opening at an output time (15 ms, every 5 ms) is recorded once and acted on after the record; a kink
    at 7 ms between output times is landed on, acted on, and not recorded."""
    loop = _loop(tmp_path, end=0.02, every=5e-3)
    step = StandInStep()
    scene = Recorder()
    loop.run(StandInDomain(step), scene, events=(Event("gate opens", 0.015, output=True), Event("kink", 0.007)))
    assert scene.outputs == pytest.approx([0.005, 0.01, 0.015, 0.02], abs=1e-15)
    assert [name for name, _ in scene.events] == ["kink", "gate opens"]
    assert [t for _, t in scene.events] == pytest.approx([0.007, 0.015], abs=1e-15)
    times = [sum(step.committed[:k + 1]) for k in range(len(step.committed))]
    assert any(t == pytest.approx(0.007, abs=1e-15) for t in times)


def test_an_output_just_after_an_event_is_recorded_at_the_event(tmp_path):
    """A layer placed at 9.97 ms, 0.03 ms before the output at 10 ms (Δt 3 ms): the output is recorded at the
    event instead of after a 0.03 ms sliver step, and the next ones keep their cadence."""
    loop = _loop(tmp_path, end=0.02)
    step = StandInStep()
    scene = Recorder()
    loop.run(StandInDomain(step), scene, events=(Event("layer 1", 0.00997),))
    assert min(step.committed) > 1e-3
    assert scene.outputs == pytest.approx([0.00997, 0.02], abs=1e-15)
    assert scene.events == [("layer 1", pytest.approx(0.00997, abs=1e-15))]
    assert step.reactions[len([t for t in np.cumsum(step.committed) if t < 0.00997 - 1e-12])] is True


def test_a_failed_step_is_halved_and_the_next_proposal_follows_it(tmp_path):
    """The first 3 ms step fails: 1.5 ms is taken and the controller grows the next from it (×1.25: 1.875 ms,
    2.344 ms), not from the 3 ms proposal. The 4.281 ms left to the output at 10 ms are taken as two halves, which
    clip the step taken but not the proposal: it grows on from 2.930 ms to 4.578 ms after the output."""
    loop = _loop(tmp_path, end=0.02, adaptive=True, max_dt=0.01)
    step = StandInStep(fails=[3e-3])
    loop.run(StandInDomain(step), Recorder())
    assert step.committed[:6] == pytest.approx([1.5e-3, 1.875e-3, 2.34375e-3, 2.140625e-3, 2.140625e-3,
                                                4.57763671875e-3])
    assert sum(step.committed) == pytest.approx(0.02, abs=1e-15)


def test_the_scene_stops_the_run_and_the_domain_remeshes_when_due(tmp_path):
    """A stop reason after the second output ends the run there; the domain remeshed every 2 steps until then."""
    loop = _loop(tmp_path, end=1.0)
    domain = StandInDomain(StandInStep(), remesh_every=2)
    assert loop.run(domain, Recorder(stop_after=2)) == "2 outputs"
    assert loop.t == pytest.approx(0.02, abs=1e-15)
    assert (loop.steps, domain.remeshes) == (8, 3)


class SignalledStep(StandInStep):
    """Sends this process `number` while solving its `at`-th step."""

    def __init__(self, number, at):
        super().__init__()
        self.number, self.at = number, at

    def solve(self, dt):
        if len(self.planned) + 1 == self.at:
            os.kill(os.getpid(), self.number)
        return super().solve(dt)


@pytest.mark.parametrize("minutes, stopped_after", [(30.0, 8), (0.0, 5)])
def test_a_stop_signal_ends_the_run_at_the_next_remesh_with_a_checkpoint(tmp_path, monkeypatch, minutes,
                                                                         stopped_after):
    """SIGTERM during the 5th step, remeshes every 4 steps: the run goes on to the remesh after the 8th step,
    checkpoints there and stops; `finish` keeps the checkpoint and raises Interrupted (exit status 128 + 15). With
    checkpoints off (checkpoint_minutes = 0) it stops after the 5th step and says it cannot be resumed. The
    handlers are restored afterwards."""
    from dolfinx_pfem.scenes import loop as loop_module

    saved = []
    monkeypatch.setattr(loop_module, "write_checkpoint", lambda comm, outdir, text, payload: saved.append(payload))
    case = load_case("column", ["time.dt=1e-3", "time.max_dt=1e-3", "time.adaptive=false", "output.every=0.01",
                                "output.fields=false", f"output.checkpoint_minutes={minutes}"])
    loop = TimeLoop(case, tmp_path, 1.0, time_control(case))
    domain = StandInDomain(SignalledStep(signal.SIGTERM, at=5), remesh_every=4)
    domain.books = lambda: {}
    before = signal.getsignal(signal.SIGTERM)
    reason = loop.run(domain, Recorder())
    assert signal.getsignal(signal.SIGTERM) is before
    assert loop.steps == stopped_after and reason.startswith("signal SIGTERM at t = ")
    assert len(saved) == (1 if minutes else 0) and ("cannot be resumed" in reason) == (not minutes)
    with pytest.raises(Interrupted) as stop:
        loop.finish()
    assert stop.value.signal == signal.SIGTERM and str(stop.value) == reason
