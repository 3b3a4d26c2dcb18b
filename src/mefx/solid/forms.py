"""The solid's weak form: the stress term, incompressibility's constraint and each
boundary condition's term or Dirichlet data (the equations: :mod:`mefx.solid.problem`);
with dynamics the inertia ρ a_{n+1−α_m} and the springs' dampers, the stress, springs and
pressures at the generalised midpoint (:mod:`mefx.solid.dynamics`).

Each loaded condition's data are Constants (with their base values and a label), so the
load factors (:mod:`mefx.solid.loads`) change them without rebuilding the form."""

from __future__ import annotations

import numpy as np
import ufl
from petsc4py import PETSc

import dolfinx

from mefx.solid.bcs import DIRICHLET, Fixed, Pressure, Spring, Traction


def weak_form(solid, u, v, q):
    """(residual, Dirichlet conditions, loads) of ``solid``'s stress ``S`` and boundary
    conditions ``bcs`` on its space ``W``, for trial state u, tests v (and q where
    incompressible). ``loads`` is [(bc, [(Constant, base value, label)])] for each loaded
    condition, in the order of ``bcs``."""
    domain, mesh, model, W = solid.domain, solid.mesh, solid.model, solid.W
    gdim, tdim = mesh.geometry.dim, mesh.topology.dim
    fdim = tdim - 1
    # the stress and the boundary terms at the midpoint (quasi-static: F, S, J, u themselves)
    F, S, J, Je, ue, ve = (solid.F_eval, solid.S_eval, solid.J, solid.J_eval, solid.u_eval,
                           solid.v_eval)
    qd = solid.policy.quadrature_degree
    dx = ufl.dx(domain=mesh, metadata={"quadrature_degree": qd})
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=domain.tags.get(fdim),
                     metadata={"quadrature_degree": qd})
    N = ufl.FacetNormal(mesh)
    residual = ufl.inner(F * S, ufl.grad(v)) * dx
    if solid.dynamics is not None and solid.dynamics.density > 0:
        residual += solid._rho * ufl.inner(solid.a_mid, v) * dx
    if q is not None:
        residual += q * (J - 1.0) * dx
    usub = (lambda c: W.sub(0).sub(c)) if model.incompressible else (lambda c: W.sub(c))
    loads: list[tuple[object, list]] = []
    dirichlet = []
    for bc in solid.bcs:
        dim, entities = domain.region(bc.region)    # an unknown name stops here
        consts = []
        if isinstance(bc, DIRICHLET):
            if dim != fdim and dim != tdim:
                raise ValueError(f"boundary condition region {bc.region!r} is not a set "
                                 "of facets or cells")
            if isinstance(bc, Fixed):
                comps = [(c, 0.0) for c in (bc.components or range(gdim))]
            else:
                if len(bc.value) != gdim:
                    raise ValueError(f"displacement on {bc.region!r} needs {gdim} "
                                     f"components, got {bc.value}")
                comps = [(c, float(x)) for c, x in enumerate(bc.value) if x is not None]
            for c, base in comps:
                if c >= gdim:
                    raise ValueError(f"component {c} on {bc.region!r} of a {gdim}D solid")
                sub = usub(c)
                dofs = dolfinx.fem.locate_dofs_topological(sub, dim, entities)
                value = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
                dirichlet.append(dolfinx.fem.dirichletbc(value, dofs, sub))
                consts.append((value, base, f"{bc.region}.{'xyz'[c]}"))
        else:
            if dim != fdim:
                raise ValueError(f"load region {bc.region!r} is not a set of facets")
            _, values = domain.regions[bc.region]
            dS = sum((ds(k) for k in values[1:]), ds(values[0]))
            if isinstance(bc, Traction) and bc.vector is not None:
                if len(bc.vector) != gdim:
                    raise ValueError(f"traction on {bc.region!r} needs {gdim} components")
                c = dolfinx.fem.Constant(mesh, np.zeros(gdim, dtype=PETSc.ScalarType))
                residual -= ufl.inner(c, v) * dS
                consts.append((c, np.asarray(bc.vector, dtype=float), f"{bc.region}.traction"))
            elif isinstance(bc, Traction):
                c = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
                residual -= c * ufl.dot(N, v) * dS
                consts.append((c, float(bc.normal), f"{bc.region}.traction"))
            elif isinstance(bc, Pressure):
                c = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
                residual += c * ufl.inner(Je * ufl.inv(F).T * N, v) * dS
                consts.append((c, float(bc.value), f"{bc.region}.pressure"))
            elif isinstance(bc, Spring):
                k = bc.stiffness
                residual += (k * ufl.dot(ue, N) * ufl.dot(v, N) if bc.normal_only
                             else k * ufl.inner(ue, v)) * dS
                if bc.damping:
                    if ve is None:
                        raise ValueError(f"the damper of the spring on {bc.region!r} needs a "
                                         "dynamic solid (Solid(..., dynamics=Dynamics(...)))")
                    c = bc.damping
                    residual += (c * ufl.dot(ve, N) * ufl.dot(v, N) if bc.normal_only
                                 else c * ufl.inner(ve, v)) * dS
            else:
                raise TypeError(f"not a boundary condition: {bc!r}")
        if bc.loaded:
            loads.append((bc, consts))
    return residual, dirichlet, loads
