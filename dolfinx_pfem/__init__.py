"""dolfinx-pfem: Particle Finite Element Method for dense granular flows on DOLFINx 0.5.2."""

__version__ = "0.1.0"
