r"""The pseudo-ECG: the potential of the tissue's currents at electrodes in an infinite,
homogeneous volume conductor (bath conductivity σ_b) around it,

    φ(x₀, t) = 1/(4π σ_b) ∫_Ω (−σ ∇V) · (x₀ − x)/|x₀ − x|³ dΩ,        σ = χ C_m D,

the primary current −σ∇V of the monodomain solution seen from x₀ (a wave travelling
towards an electrode deflects it upwards). D is the run's diffusion tensor in cm²/ms, so
with χ [1/cm] and C_m [µF/cm²] σ is in mS/cm and φ in the unit of V (mV for an ionic
model in mV; the nondimensional u of Fenton–Karma otherwise). On the 2D slab the tissue
is the plane z = 0 with unit thickness (φ per cm of thickness) and an electrode sits
anywhere in space, above it or in its plane.

With a solid the integral is read in one of two frames: ``reference`` (x = X: the sources
where the tissue was) or ``deformed`` (x = X + u(X), written on the reference mesh:
∫_Ω D ∇_X V · Fᵀ (x₀ − x)/|x₀ − x|³ dX, which is the deformed-frame integral exactly
because the EP's D is the pull-back J F⁻¹ d F⁻ᵀ of the deformed tensor).

Leads are differences of electrode potentials; :data:`TWELVE_LEADS` builds the standard
set from electrodes named RA, LA, LL and V1–V6 (Wilson's central terminal W = (RA + LA +
LL)/3).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx
import dolfinx.fem.petsc  # noqa: F401

from mefx.analysis.base import Outputs, RunFolder
from mefx.io.names import ECG_TIME


def twelve_leads(phi: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The limb, augmented and precordial leads from electrodes RA, LA, LL (and V1–V6 where
    given): I = LA − RA, II = LL − RA, III = LL − LA, aVR = RA − (LA + LL)/2, …, Vk − W."""
    ra, la, ll = phi["RA"], phi["LA"], phi["LL"]
    w = (ra + la + ll) / 3.0
    leads = {"I": la - ra, "II": ll - ra, "III": ll - la, "aVR": ra - 0.5 * (la + ll),
             "aVL": la - 0.5 * (ra + ll), "aVF": ll - 0.5 * (ra + la)}
    leads |= {f"V{k}": phi[f"V{k}"] - w for k in range(1, 7) if f"V{k}" in phi}
    return leads


TWELVE_LEADS = ("RA", "LA", "LL")


@dataclass(frozen=True)
class EcgSettings:
    """Electrodes (name → position, cm), σ_b and χ C_m (so σ = χ C_m D), the frame with a
    solid, and how often to sample (ms)."""

    electrodes: dict[str, tuple[float, ...]]
    sigma_b: float = 2.0                  # mS/cm (0.2 S/m, a torso's order)
    chi_cm: float = 1400.0                # χ C_m, µF/cm³
    frame: str = "reference"
    interval: float = 1.0
    quadrature_degree: int = 4

    def __post_init__(self):
        if self.frame not in ("reference", "deformed"):
            raise ValueError(f"frame must be 'reference' or 'deformed', got {self.frame!r}")
        if not self.electrodes:
            raise ValueError("name at least one electrode")


class PseudoECG(Outputs):
    """Observer: φ at each electrode every ``interval`` ms (and at the start). Without a
    solid each electrode's φ is a fixed linear functional of V, assembled once into a
    vector (a sample is a dot product); with one, the forms are assembled at each sample
    from the current D (and displacement)."""

    category = "analysis"

    def __init__(self, settings: EcgSettings):
        self.settings = settings
        self.t: list[float] = []
        self.phi: dict[str, list[float]] = {name: [] for name in settings.electrodes}

    def start(self, sim):
        s = self.settings
        self._every = max(1, int(round(s.interval / sim.dt)))
        self._comm = sim.comm
        self._owned = sim.V.dofmap.index_map.size_local
        self._u = sim.u
        from mefx.io.figures import Potential

        self.unit = Potential.of(sim.setup.ionic).unit
        fb = self._feedback = sim.feedback
        if fb is None:                      # φ_k = b_k · V, b_k assembled once
            self._vectors = [assemble_local(f) for f in lead_forms(sim.V, sim.monodomain.D, s)]
        else:                               # D (and u) change: the forms read them each sample
            disp = fb.displacement() if s.frame == "deformed" else None
            self._forms = lead_forms(sim.V, sim.monodomain.D, s, disp, potential=sim.u)
        self._sample(sim)

    def _sample(self, sim):
        if self._feedback is None:
            u = self._u.x.array[: self._owned]
            values = self._comm.allreduce(np.array([b @ u for b in self._vectors]), op=MPI.SUM)
        else:
            if self.settings.frame == "deformed":
                self._feedback.displacement()          # brings u(X) to this step
            values = [self._comm.allreduce(dolfinx.fem.assemble_scalar(f), op=MPI.SUM)
                      for f in self._forms]
        self.t.append(sim.t)
        for name, v in zip(self.phi, values):
            self.phi[name].append(float(v))

    def after_step(self, sim):
        if sim.n % self._every == 0:
            self._sample(sim)

    def checkpoint_state(self) -> dict:
        """The samples so far (the same on every rank)."""
        return {"t": list(self.t), "phi": {k: list(v) for k, v in self.phi.items()}}

    def restore_state(self, state: dict) -> None:
        self.t = list(state["t"])
        self.phi = {k: list(v) for k, v in state["phi"].items()}

    def signals(self) -> dict[str, np.ndarray]:
        """Electrode potentials, and the twelve leads when RA, LA and LL are electrodes."""
        phi = {k: np.asarray(v) for k, v in self.phi.items()}
        if all(name in phi for name in TWELVE_LEADS):
            phi |= {f"lead {k}": v for k, v in twelve_leads(phi).items()}
        return phi

    def finish(self, sim):
        t = np.asarray(self.t)
        out = {}
        for name, v in self.signals().items():
            out[name] = intervals(t, v)
        return {"ecg": {"electrodes": {k: list(map(float, p)) for k, p in
                                       self.settings.electrodes.items()},
                        "sigma_b_mS_per_cm": self.settings.sigma_b, "frame": self.settings.frame,
                        "samples": len(t), "interval_ms": self.settings.interval,
                        "signals": out, "rule": INTERVAL_RULE}}

    def write_outputs(self, run: RunFolder) -> None:
        """ecg.csv (t_ms, one column per electrode and lead) and ecg.png."""
        folder = run.folder
        sig = self.signals()
        with open(folder / "ecg.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([ECG_TIME, *sig])
            for k, t in enumerate(self.t):
                w.writerow([f"{t:.10g}", *(f"{v[k]:.10g}" for v in sig.values())])
        from mefx.io import figures

        figures.ecg(folder / "ecg.png", np.asarray(self.t), sig, self.unit)


INTERVAL_RULE = ("baseline 0 (tissue all at rest, or all depolarised, gives φ = 0); QRS: the "
                 "first stretch (gaps under 5 ms joined) where |φ| ≥ 5 % of its maximum; QT: "
                 "from the QRS onset to the last sample where |φ| ≥ 10 % of the largest |φ| "
                 "after the QRS (the end of the T wave); none for a flat signal")


def intervals(t: np.ndarray, phi: np.ndarray) -> dict:
    """QRS duration and QT interval of one signal by :data:`INTERVAL_RULE`, with its extremes."""
    t, phi = np.asarray(t, dtype=float), np.asarray(phi, dtype=float)
    out = {"min": float(phi.min()) if len(phi) else None,
           "max": float(phi.max()) if len(phi) else None, "qrs_ms": None, "qt_ms": None}
    size = np.abs(phi)
    if len(t) < 3 or not size.max() > 0:
        return out
    big = np.flatnonzero(size >= 0.05 * size.max())
    gaps = np.flatnonzero(np.diff(t[big]) >= 5.0)
    onset, end = big[0], (big[gaps[0]] if len(gaps) else big[-1])
    out["qrs_ms"] = float(t[end] - t[onset])
    after = size[end + 1:]
    if len(after) and after.max() > 0:
        last = end + 1 + np.flatnonzero(after >= 0.1 * after.max())[-1]
        out["qt_ms"] = float(t[last] - t[onset])
    return out


def lead_forms(V, D, settings: EcgSettings, displacement=None, potential=None) -> list:
    """One compiled form per electrode: linear in a test function of V, or with
    ``potential`` (a Function of V) the scalar φ itself. ``D``: the diffusion tensor (UFL);
    ``displacement``: u(X) for the deformed frame."""
    mesh = V.mesh
    gdim = mesh.geometry.dim
    X = ufl.SpatialCoordinate(mesh)
    grad_v = ufl.grad(ufl.TestFunction(V) if potential is None else potential)
    D = D * ufl.Identity(gdim) if len(ufl.shape(D)) == 0 else D
    # σ/(4π σ_b) per D: χ C_m D [µF/cm³ · cm²/ms = mS/cm] is σ in σ_b's unit, mS/cm
    scale = settings.chi_cm / (4.0 * np.pi * settings.sigma_b)
    x = X if displacement is None else X + displacement
    F = ufl.Identity(gdim) if displacement is None else ufl.Identity(gdim) + ufl.grad(displacement)
    dx = ufl.dx(metadata={"quadrature_degree": settings.quadrature_degree})
    forms = []
    for p in settings.electrodes.values():
        p = np.asarray(p, dtype=float)
        d = dolfinx.fem.Constant(mesh, p[:gdim].copy()) - x
        height2 = float(np.sum(p[gdim:] ** 2))            # out of the slab's plane
        r3 = (ufl.inner(d, d) + height2) ** 1.5
        forms.append(dolfinx.fem.form(-scale * ufl.inner(D * grad_v, F.T * d) / r3 * dx))
    return forms


def assemble_local(form) -> np.ndarray:
    """The owned part of an assembled vector (ghost contributions summed in)."""
    b = dolfinx.fem.assemble_vector(form)
    b.scatter_reverse(dolfinx.la.InsertMode.add)
    return b.array[: b.index_map.size_local].copy()
