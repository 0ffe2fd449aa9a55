"""The kinds of failure and stop a user can meet, mapped to exit codes by the CLI."""


class ConfigError(ValueError):
    """Bad input: a case file or an override names an unknown key or a bad value (exit status 2)."""


class SimulationError(RuntimeError):
    """A run that cannot continue numerically (NaN, inverted element, no convergence); exit status 1.

    The message is the diagnosis: what failed, at which time and step, and what was tried.
    """


class Interrupted(Exception):
    """A run stopped by a signal after writing its summary so far (and, unless checkpoints are off, a checkpoint to
    resume from); exit status 128 + `signal`. The message says where it stopped and how to continue."""

    def __init__(self, message: str, signal: int):
        super().__init__(message)
        self.signal = signal
