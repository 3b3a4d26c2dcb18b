"""Per-node activation, 90 % repolarisation and APD maps
(:class:`mefx.analysis.maps.RepolarisationMaps`), for a run with an output folder."""

from __future__ import annotations

from mefx.analysis.registry import ObserverSpec, Section, builtin


class MapsKeys(Section):
    maps: bool = True
    """Activation, 90 % repolarisation, APD90 and fixed-threshold APD per node for a run
    with an output folder (maps.bp for ParaView, maps.npz, apd90.png, repolarisation.png)."""


def build(sc, ctx) -> list:
    a = sc.analysis
    if not a.maps:
        return []
    from mefx.analysis.maps import RepolarisationMaps

    return [RepolarisationMaps(a.activation_threshold, a.apd_threshold,
                               float(ctx.sim.setup.ionic.u_rest))]


DECLARED = builtin(ObserverSpec("maps", MapsKeys, build, needs_folder=True, order=40,
                            outputs=("maps.bp", "maps.npz", "apd90.png", "repolarisation.png")))
