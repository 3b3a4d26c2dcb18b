"""The named choices of the solvers, as a scenario writes them, kept apart from the solvers
(:mod:`mefx.monodomain`, :mod:`mefx.ionic_current`, which import these) so that a scenario
is checked without importing dolfinx or PETSc."""

MASS_KINDS = ("consistent", "lumped")
"""The monodomain mass matrix: consistent (∫ φ_i φ_j) or lumped (vertex quadrature)."""
SOLVERS = ("cg", "lu")
"""The monodomain linear solver: conjugate gradients or a direct factorisation (MUMPS)."""
PRECONDITIONERS = ("jacobi", "icc")
"""The preconditioner of CG: Jacobi or incomplete Cholesky."""
CURRENTS = ("nodal", "quadrature")
"""Where the ionic current is evaluated: at the nodes (ICI) or the quadrature points (SVI)."""
