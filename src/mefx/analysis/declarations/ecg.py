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


# built before the wavelength (as ever: a checkpoint holds their states in that order), its
# key after the wavelength's
DECLARED = builtin(ObserverSpec("ecg", EcgKeys, build, order=20, keys_order=35,
                            outputs=("ecg.csv", "ecg.png")))
