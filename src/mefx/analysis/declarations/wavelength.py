"""The AP wavelength at one time (:class:`mefx.analysis.wavelength.WavelengthAt`), on the
deformed and on the reference positions; it writes no file (its numbers are in
summary.json)."""

from __future__ import annotations

from pydantic import Field

from mefx.analysis.registry import NonNegFloat, ObserverSpec, Section, builtin


class WavelengthKeys(Section):
    """``wavelength_at_ms``: the AP wavelength (u > ``wavelength_threshold`` on the centre
    line, docs: model, §Measurements) at that time, deformed and reference."""

    wavelength_at_ms: NonNegFloat | None = None
    """Time at which the AP wavelength is measured, ms."""
    wavelength_threshold: float = Field(0.1, gt=0, lt=1)
    """Potential above which a node is inside the action potential (wavelength)."""


def build(sc, ctx) -> list:
    a = sc.analysis
    if a.wavelength_at_ms is None:
        return []
    from mefx.analysis.wavelength import WavelengthAt

    return [WavelengthAt(a.wavelength_at_ms, a.wavelength_threshold, ctx.displacement),
            WavelengthAt(a.wavelength_at_ms, a.wavelength_threshold, label="wavelength_reference")]


def preflight(sc, sim) -> list[str]:
    if sc.analysis.wavelength_at_ms is not None and sc.mesh.kind != "slab":
        return ["analysis.wavelength_at_ms: the wavelength is read on the slab's centre line; "
                f"this is a {sc.mesh.kind} mesh"]
    return []


DECLARED = builtin(ObserverSpec("wavelength", WavelengthKeys, build, preflight=preflight,
                                order=30))
