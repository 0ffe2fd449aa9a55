"""The two kinds of failure a user can meet, mapped to exit codes by the CLI."""


class ConfigError(ValueError):
    """Bad input: a case file or an override names an unknown key or a bad value (exit status 2)."""


class SimulationError(RuntimeError):
    """A run that cannot continue numerically (NaN, inverted element, no convergence); exit status 1.

    The message is the diagnosis: what failed, at which time and step, and what was tried.
    """
