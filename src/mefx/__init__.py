"""mefx: cardiac electromechanics with mechano-electric feedback on FEniCSx.

The PyPI build of dolfinx links against the MPI that mpi4py loads: ``mpi4py.MPI`` must be
imported before dolfinx or petsc4py, or ``libmpi.so.12`` is not found. Importing it here,
first, makes every ``import mefx...`` safe in any order.
"""

from mpi4py import MPI  # noqa: F401  (must precede dolfinx / petsc4py)

__version__ = "0.1.0"
