"""Forms and elements compiled once per run (`dolfinx_pfem.compiled_forms`), bound to each new mesh after a remesh.

A form bound to compiled code must assemble exactly what `dolfinx.fem.form` gives on the same mesh, its
coefficients in the compiled code's order; a slot given another form is an error; and over a scene's remeshes
every step form keeps its full UFL signature (the invariant the reuse rests on), for the silo (contact,
axisymmetric), the mill with free rods and the nonlocal μ(I) column.
"""

import functools

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from dolfinx_pfem import scenes
from dolfinx_pfem.compiled_forms import FormCompiler
from dolfinx_pfem.config import load_case


def _square(nx: int, ny: int):
    return mesh.create_unit_square(MPI.COMM_WORLD, nx, ny)


def _jacobian(msh, forms: FormCompiler, slot: str = "jacobian"):
    """J = ∂F/∂a of F = (b g + a²) v dx with a created last: the compiled J keeps only a, the third of the
    form's original coefficients, so binding by position matters. Returns (bound form, fem.form of it)."""
    space = forms.space(msh, ufl.FiniteElement("Lagrange", msh.ufl_cell(), 1))
    b, g, a = (fem.Function(space) for _ in range(3))
    b.interpolate(lambda x: 1.0 + x[0])
    g.interpolate(lambda x: 2.0 + x[1] ** 2)
    a.interpolate(lambda x: 3.0 + x[0] * x[1])
    v, du = ufl.TestFunction(space), ufl.TrialFunction(space)
    residual = (b * g + a * a) * v * ufl.dx
    jacobian = ufl.derivative(residual, a, du)
    return forms.form(slot, jacobian), fem.form(jacobian)


def _matrix_norm(form) -> float:
    matrix = fem_petsc.assemble_matrix(form)
    matrix.assemble()
    norm = matrix.norm(PETSc.NormType.FROBENIUS)
    matrix.destroy()
    return norm


def test_a_form_bound_on_a_new_mesh_assembles_what_fem_form_does():
    forms = FormCompiler()
    first, reference = _jacobian(_square(4, 4), forms)
    assert np.isclose(_matrix_norm(first), _matrix_norm(reference), rtol=1e-14)
    bound, reference = _jacobian(_square(5, 7), forms)
    assert forms.compiled == 1 and forms.reused == 1
    assert bound.ufcx_form.original_coefficient_position[0] == 2
    assert np.isclose(_matrix_norm(bound), _matrix_norm(reference), rtol=1e-14)


def test_a_space_built_from_a_compiled_element_has_fem_functionspace_dofmap():
    forms = FormCompiler()
    msh = _square(3, 3)
    element = ufl.MixedElement([ufl.VectorElement("Lagrange", msh.ufl_cell(), 1),
                                ufl.FiniteElement("Lagrange", msh.ufl_cell(), 1)])
    forms.space(msh, element)
    other = _square(4, 6)
    compiled = forms.space(other, element)
    reference = fem.FunctionSpace(other, element)
    assert np.array_equal(compiled.dofmap.list.array, reference.dofmap.list.array)
    assert np.array_equal(compiled.sub(1).dofmap.list.array, reference.sub(1).dofmap.list.array)


def test_a_slot_given_another_form_is_an_error():
    forms = FormCompiler()
    msh = _square(2, 2)
    space = forms.space(msh, ufl.FiniteElement("Lagrange", msh.ufl_cell(), 1))
    f = fem.Function(space)
    forms.form("load", f * ufl.TestFunction(space) * ufl.dx)
    with pytest.raises(RuntimeError, match="'load'"):
        forms.form("load", f * ufl.TestFunction(space) * ufl.ds)


RUNS = {
    "silo": ("silo-quick", ["silo.diameter=1.0", "silo.fill_height=0.6", "silo.outlet_diameter=0.24",
                            "silo.outlet_edge_radius=0.01", "silo.fill_time=0.05", "silo.outlet_open_time=0.05",
                            "mesh.size=0.1", "mesh.fine_size=0.05", "time.end=0.1", "mesh.remesh_every=2"]),
    "mill_rods": ("mill", ["mesh.size=0.008", "mesh.fine_size=0.008", "mill.ramp_time=0.01", "mill.revolutions=0.005",
                           "mill.rods=[{diameter = 0.02, count = 2, density = 7850.0}]", "mill.step_angle=1.0",
                           "time.max_dt=1e-3", "mesh.remesh_every=2"]),
    "column_nonlocal": ("column-mu-i", ["column.width=0.1", "column.height=0.1", "mesh.size=0.02",
                                        "mesh.fine_size=0.02", "material.nonlocal_amplitude=0.5", "time.end=0.02",
                                        "time.max_dt=2e-3",
                                        "mesh.remesh_every=2"]),
}


@pytest.mark.serial
@pytest.mark.parametrize("name", sorted(RUNS))
def test_every_step_form_keeps_its_signature_over_remeshes(name, tmp_path, monkeypatch):
    compilers = []

    def checking_compiler():
        compiler = FormCompiler(check_signatures=True)
        compilers.append(compiler)
        return compiler

    monkeypatch.setattr("dolfinx_pfem.scenes.common.FormCompiler", checking_compiler)
    base, overrides = RUNS[name]
    case = load_case(base, overrides + ["output.fields=false", "output.figures=false"])
    scenes.run(case, tmp_path)
    compiler, = compilers
    assert compiler.compiled >= 10
    assert compiler.reused >= 2 * compiler.compiled
