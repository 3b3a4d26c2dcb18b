"""The solid's fibre directions: a constant axis as a unit vector, the (f0, s0, n0) a
:class:`~mefx.solid.problem.Solid` is given, and the fibre stretch λ = abs(F f0)."""

from __future__ import annotations

import numpy as np
import ufl


def unit_fibre(fibre, dim: int) -> tuple[float, ...]:
    """A constant fibre axis as a unit vector of the mesh's dimension (e1 when None)."""
    if fibre is None:
        return (1.0,) + (0.0,) * (dim - 1)
    f = np.asarray(fibre, dtype=float)
    if f.shape != (dim,) or not np.linalg.norm(f) > 0:
        raise ValueError(f"the fibre axis must be a nonzero vector of {dim} components, got {fibre}")
    return tuple(float(v) for v in f / np.linalg.norm(f))


def fibre_stretch(F, f0):
    """λ = √(f0 · C f0), C = FᵀF: the length of F f0 (UFL)."""
    return ufl.sqrt(ufl.inner(f0, F.T * F * f0))


def fibre_vectors(fibres, dim: int):
    """((f0, s0, n0) as UFL vectors, whether they are a field): from a constant axis (a
    tuple of numbers, or None: e1) or from UFL vectors / Functions as given."""
    if fibres is None or (len(fibres) and all(isinstance(v, (int, float)) for v in fibres)):
        return (ufl.as_vector(list(unit_fibre(fibres, dim))),), False
    return tuple(fibres), True
