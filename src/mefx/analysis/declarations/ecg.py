"""The pseudo-ECG (:class:`mefx.analysis.ecg.PseudoECG`) at the electrodes of
``[analysis.ecg]``."""

from __future__ import annotations

from typing import Literal

from pydantic import field_validator

from mefx import tissue
from mefx.analysis.registry import ObserverSpec, PositiveFloat, Section, builtin


class EcgConfig(Section):
    """The pseudo-ECG (:mod:`mefx.analysis.ecg`): φ(x₀) = 1/(4π σ_b) ∫ (−σ∇V)·(x₀ − x)/abs(x₀ − x)³
    dΩ with σ = χ C_m D, at named electrodes in an infinite bath around the tissue;
    ``ecg.csv`` (t_ms and a column per electrode, and the twelve leads when electrodes RA,
    LA, LL (and V1–V6) are named), ``ecg.png``, QRS and QT in the summary."""

    electrodes: dict[str, tuple[float, float] | tuple[float, float, float]]
    """Name → position, cm (names are yours; RA, LA, LL, V1–V6 also give the twelve leads).
    On the 2D slab a third component is the height above its plane z = 0. An electrode
    inside the tissue is refused."""
    sigma_b: str = "2 mS/cm"
    """Conductivity of the bath around the tissue, with its unit (0.2 S/m: a torso's order)."""
    frame: Literal["reference", "deformed"] = "reference"
    """With [mechanics]: the sources where the tissue was (``reference``) or where it is."""
    interval: PositiveFloat = 1.0
    """Time between samples, ms."""

    @field_validator("sigma_b", mode="before")
    @classmethod
    def _conductivity(cls, v):
        try:
            tissue.quantity(v, "sigma")
        except tissue.UnitError as e:
            raise ValueError(str(e)) from None
        return v

    @field_validator("electrodes")
    @classmethod
    def _some(cls, v):
        if not v:
            raise ValueError("name at least one electrode")
        return v

    def settings(self, chi_cm: float):
        from mefx.analysis.ecg import EcgSettings

        return EcgSettings({k: tuple(p) for k, p in self.electrodes.items()},
                           sigma_b=1e3 * tissue.quantity(self.sigma_b, "sigma"), chi_cm=chi_cm,
                           frame=self.frame, interval=self.interval)


class EcgKeys(Section):
    ecg: EcgConfig | None = None
    """The pseudo-ECG at named electrodes ([analysis.ecg])."""


def build(sc, ctx) -> list:
    if sc.analysis.ecg is None:
        return []
    from mefx.analysis.ecg import PseudoECG

    t = sc.tissue.build() if sc.tissue is not None else tissue.Tissue()
    return [PseudoECG(sc.analysis.ecg.settings(t.chi * t.cm))]


def preflight(sc, sim) -> list[str]:
    """Each electrode has the mesh's dimension (or 3 on a 2D mesh: a height above it) and
    lies outside the tissue, where the pseudo-ECG's integrand is not singular."""
    if sc.analysis.ecg is None:
        return []
    import dolfinx.geometry as dg
    import numpy as np
    from mpi4py import MPI

    electrodes, dim = sc.analysis.ecg.electrodes, sim.mesh.geometry.dim
    out, tree = [], None
    for name, p in electrodes.items():
        if len(p) not in (dim, 3):
            out.append(f"analysis.ecg.electrodes.{name}: {len(p)} components on a {dim}D mesh")
            continue
        if len(p) == 3 and dim == 2 and p[2] != 0.0:
            continue                              # above the slab's plane
        if tree is None:
            tree = dg.bb_tree(sim.mesh, dim)
        point = np.zeros((1, 3))
        point[0, : len(p)] = p
        cells = dg.compute_colliding_cells(sim.mesh, dg.compute_collisions_points(tree, point), point)
        if sim.comm.allreduce(len(cells.links(0)), op=MPI.SUM):
            out.append(f"analysis.ecg.electrodes.{name}: {tuple(p)} lies inside the tissue, "
                       "where the volume-conductor integral is singular; place it outside")
    return out


# built before the wavelength (as ever: a checkpoint holds their states in that order), its
# key after the wavelength's
DECLARED = builtin(ObserverSpec("ecg", EcgKeys, build, preflight=preflight, order=20,
                                keys_order=35, outputs=("ecg.csv", "ecg.png")))
