"""Where waves start: the sources of an activation map. A source is a node outside the
stimulated strip activated before every one of its mesh neighbours (a local minimum of
activation time); a planar wave from the strip has none, a wave started elsewhere (the
stretched corners under strong SAC) one per starting place."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def sources(coords, cells, times, strip_width: float, cluster: float) -> list[dict]:
    """Local minima of the nodal activation times outside x ≤ ``strip_width``, merged into
    groups closer than ``cluster`` cm; each with its earliest time and place."""
    coords, cells, t = np.asarray(coords), np.asarray(cells), np.asarray(times, float)
    tt = np.where(np.isfinite(t), t, np.inf)
    edges = np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]])
    edges = np.concatenate([edges, edges[:, ::-1]])
    nb_min = np.full(len(t), np.inf)
    np.minimum.at(nb_min, edges[:, 0], tt[edges[:, 1]])
    is_src = np.isfinite(tt) & (tt < nb_min) & (coords[:, 0] > strip_width + 1e-9)
    idx = np.flatnonzero(is_src)
    if not len(idx):
        return []
    d = np.linalg.norm(coords[idx, None, :] - coords[None, idx, :], axis=2)
    i, j = np.nonzero(d < cluster)
    labels = connected_components(coo_matrix((np.ones(len(i)), (i, j)),
                                             shape=(len(idx), len(idx))), directed=False)[1]
    lx, ly = coords[:, 0].max(), coords[:, 1].max()
    corners = np.array([[0, 0], [lx, 0], [0, ly], [lx, ly]])
    out = []
    for lab in np.unique(labels):
        members = idx[labels == lab]
        k = members[np.argmin(tt[members])]
        out.append({"t_ms": float(tt[k]), "at_cm": [float(v) for v in coords[k]],
                    "nodes": int(len(members)),
                    "corner_distance_cm": float(np.min(np.linalg.norm(corners - coords[k], axis=1)))})
    return sorted(out, key=lambda s: s["t_ms"])
