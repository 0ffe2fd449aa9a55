"""UFL forms only: the mixed displacement-pressure step, its stabilisation and the geometric model.

No assembly, no PETSc, no numpy state lives here: every function maps spaces, coefficients and
parameters to UFL expressions or forms, so the solver can compile them once per mesh.
"""
