"""The beat's two meshes: the EP on the solid's mesh refined ``ep_refinement`` times
(:class:`~mefx.mesh_pair.NestedMeshes`), or on the solid's own mesh (0,
:class:`~mefx.mesh_pair.SameMesh`: nothing moves, the beat as it was). They are two of the
run's mesh pairs (:mod:`mefx.mesh_pair`, where the transfers are described), named here as
the beat has always imported them.
"""

from __future__ import annotations

from mefx.mesh_pair import NestedMeshes, SameMesh
from mefx.mesh_pair import nested_pair as beat_meshes

OneMesh = SameMesh
"""The EP on the solid's mesh (:class:`mefx.mesh_pair.SameMesh`)."""

__all__ = ["NestedMeshes", "OneMesh", "SameMesh", "beat_meshes"]
