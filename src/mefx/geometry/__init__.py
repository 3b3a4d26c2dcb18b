"""Geometries: a mesh, its named regions, its fibres and the unit of its coordinates.

A geometry is a small frozen description that a scenario names: the paper's
:class:`Slab`, a :class:`Block` (2D rectangles and 3D boxes of simplices or of
quadrilaterals/hexahedra) or a :class:`MeshFile` (gmsh ``.msh`` or XDMF with tags). Its
``domain(comm)`` builds the :class:`Domain` the solvers run on: the dolfinx mesh in cm, the
cell and facet tags and the names of the regions they mark. Stimuli and probes refer to a
region by name or by a box/disc in physical coordinates (cm), never to "the slab's left
edge" in code. Fibres (:mod:`mefx.geometry.fibres`) are a constant direction, a rule or a
field read from a file.
"""

from mefx.geometry.boxes import CELLS, DIAGONALS, Block, Slab
from mefx.geometry.domain import Domain, GeometryError
from mefx.geometry.meshfile import MeshFile
from mefx.geometry.nodes import nearest_node

__all__ = ["Block", "CELLS", "DIAGONALS", "Domain", "GeometryError", "MeshFile", "Slab",
           "nearest_node"]
