"""Each form and finite element of a run compiled once; after a remesh only the new mesh's data are bound to it.

A PFEM run rebuilds its step after every remesh: a new mesh, new spaces, functions and forms, yet the same UFL
forms up to the mesh and the functions in them. `dolfinx.fem.form` would, for every form of every rebuild,
re-derive the form's UFL signature and look its module up in the JIT cache on disk (a few ms per form, more than
the rest of the rebuild). `FormCompiler.form(slot, ufl_form)` compiles a slot once per run; afterwards it binds
the new argument spaces, coefficients, constants and subdomain tags to the compiled code, which is what
`dolfinx.fem.form` does after its lookup. `FormCompiler.space(msh, element)` does the same for a function
space: the element's compiled code is kept, only the dofmap is built on the new mesh.

Invariant: a slot always receives the same UFL form up to its mesh and terminals, its coefficients created in the
same order (each builder's code is deterministic). At every reuse the form's fingerprint (the mesh's coordinate
element; integral types, subdomain ids and metadata; argument, coefficient and constant elements and shapes, in
order) must equal the compiled one's, else it is an error; `check_signatures=True` also compares the full UFL
signatures, also on an empty JIT cache. Guarded by
tests/test_compiled_forms.py and the golden runs (tests/test_golden_runs.py), which compare whole runs digit
for digit with runs made by `dolfinx.fem.form`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import cpp as _cpp
from dolfinx import fem, jit
from dolfinx.fem.forms import FormMetaClass
from petsc4py import PETSc

if np.dtype(PETSc.ScalarType) != np.float64:
    raise ImportError("dolfinx_pfem needs a real double-precision PETSc")

_Form = type("Form", (FormMetaClass, _cpp.fem.Form_float64), {})
_INTEGRAL_TYPES = {"cell": _cpp.fem.IntegralType.cell, "exterior_facet": _cpp.fem.IntegralType.exterior_facet,
                   "interior_facet": _cpp.fem.IntegralType.interior_facet, "vertex": _cpp.fem.IntegralType.vertex}


@dataclass(frozen=True)
class _CompiledForm:
    ufcx_form: object
    module: object          # keeps the compiled library loaded
    code: tuple
    fingerprint: tuple
    signature: str | None


@dataclass(frozen=True)
class _CompiledElement:
    ufcx_element: object
    ufcx_dofmap: object
    module: object
    cpp_element: object


def fingerprint(form: ufl.Form) -> tuple:
    """What must not change for compiled code to serve `form`: its mesh's coordinate element, its integrals' types,
    subdomains and metadata and the elements and shapes of its arguments, coefficients and constants, in the order
    the compiled code takes them."""
    integrals = tuple((i.integral_type(), str(i.subdomain_id()), repr(sorted(i.metadata().items())))
                      for i in form.integrals())
    # The coordinate element's variant is left out: FFCx sets an unset one when it first compiles on a mesh.
    element = form.ufl_domain().ufl_coordinate_element()
    coordinates = (element.family(), element.degree(), element.value_shape(), element.cell().cellname())
    arguments = tuple((a.number(), a.part(), a.ufl_element()) for a in form.arguments())
    coefficients = tuple(c.ufl_element() for c in form.coefficients())
    constants = tuple(c.ufl_shape for c in form.constants())
    return coordinates, integrals, arguments, coefficients, constants


class FormCompiler:
    """The compiled forms and elements of one run (one PFEM domain), by slot name and by element.

    Args:
        check_signatures: also compare the full UFL signature of a form at every reuse (slow; for tests).
    """

    def __init__(self, check_signatures: bool = False):
        self.check_signatures = check_signatures
        self._forms: dict[str, _CompiledForm] = {}
        self._elements: dict[ufl.FiniteElementBase, _CompiledElement] = {}
        self.compiled = 0        # forms compiled (looked up by signature)
        self.reused = 0          # forms bound to code compiled earlier in the run

    def form(self, slot: str, form: ufl.Form):
        """The DOLFINx form of `form` (real, double precision), compiled on the first call with this `slot`."""
        known = self._forms.get(slot)
        mesh = form.ufl_domain().ufl_cargo()
        if known is None:
            ufcx_form, module, code = jit.ffcx_jit(mesh.comm, form, form_compiler_params={"scalar_type": "double"})
            signature = form.signature() if self.check_signatures else None
            known = _CompiledForm(ufcx_form, module, code, fingerprint(form), signature)
            self._forms[slot] = known
            self.compiled += 1
        else:
            if fingerprint(form) != known.fingerprint:
                raise RuntimeError(f"form slot {slot!r} was given a form of another structure than it was compiled "
                                   "for; each slot must receive one form")
            if self.check_signatures and form.signature() != known.signature:
                raise RuntimeError(f"form slot {slot!r}: the UFL signature changed since it was compiled")
            self.reused += 1
        return self._bind(known, form, mesh)

    @staticmethod
    def _bind(known: _CompiledForm, form: ufl.Form, mesh):
        """`form`'s spaces, coefficients, constants and subdomain tags bound to the compiled code (as
        `dolfinx.fem.form` binds them after compiling)."""
        spaces = [a.ufl_function_space()._cpp_object for a in form.arguments()]
        original = form.coefficients()
        positions = known.ufcx_form.original_coefficient_position
        coefficients = [original[positions[i]]._cpp_object for i in range(known.ufcx_form.num_coefficients)]
        constants = [c._cpp_object for c in form.constants()]
        tags, = list(form.subdomain_data().values())
        subdomains = {kind: tags.get(name) for name, kind in _INTEGRAL_TYPES.items()}
        return _Form(known.ufcx_form, spaces, coefficients, constants, subdomains, mesh, known.module.ffi,
                     known.code)

    def space(self, msh, element: ufl.FiniteElementBase) -> fem.FunctionSpace:
        """The function space of `element` on `msh`; the element is compiled once per run."""
        known = self._elements.get(element)
        if known is None:
            (ufcx_element, ufcx_dofmap), module, _ = jit.ffcx_jit(msh.comm, element)
            cpp_element = _cpp.fem.FiniteElement(module.ffi.cast("uintptr_t", module.ffi.addressof(ufcx_element)))
            known = _CompiledElement(ufcx_element, ufcx_dofmap, module, cpp_element)
            self._elements[element] = known
        ffi = known.module.ffi
        dofmap = _cpp.fem.create_dofmap(msh.comm, ffi.cast("uintptr_t", ffi.addressof(known.ufcx_dofmap)),
                                        msh.topology, known.cpp_element)
        return fem.FunctionSpace(msh, element, cppV=_cpp.fem.FunctionSpace(msh._mesh, known.cpp_element, dofmap))
