"""The biventricle's shape rules (:class:`mefx.geometry.biventricle.Biventricle`), apart
from its mesh so that the beat file's schema (:mod:`mefx.beat.config`, which loads no
dolfinx) refuses a shape with the geometry's own words."""

from __future__ import annotations

import math
import numbers

import numpy as np

from mefx.errors import GeometryError


def _real(value) -> bool:
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and math.isfinite(value))


def _check_angle(name: str, value: float) -> None:
    if not (_real(value) and -180 <= value <= 180):
        raise GeometryError(f"{name} must be an angle within ±180°, got {value!r}")


def _check_angles(prefix: str, helix_deg) -> None:
    if not (isinstance(helix_deg, (tuple, list)) and len(helix_deg) == 2):
        raise GeometryError(f"{prefix}.helix_deg must be two angles (endocardium, "
                            f"epicardium) in degrees, got {helix_deg!r}")
    for k, a in enumerate(helix_deg):
        _check_angle(f"{prefix}.helix_deg[{k}]", a)


def _check_axes(name: str, value, count: int) -> None:
    if not (isinstance(value, (tuple, list)) and len(value) == count
            and all(_real(a) and a > 0 for a in value)):
        which = "two positive semi-axes (short, long" if count == 2 else \
            "three positive semi-axes (x, y, z"
        raise GeometryError(f"biventricle.{name} must be {which}; cm), got {value!r}")


def check_biventricle(b) -> None:
    """Raise :class:`GeometryError` naming the first of ``b``'s fields (a Biventricle's:
    lv_endo, lv_epi, rv_endo, rv_epi, rv_x, base_z, h, order, helix_deg) that does not
    make a biventricle (see :class:`~mefx.geometry.biventricle.Biventricle`)."""
    _check_axes("lv_endo", b.lv_endo, 2)
    _check_axes("lv_epi", b.lv_epi, 2)
    _check_axes("rv_endo", b.rv_endo, 3)
    _check_axes("rv_epi", b.rv_epi, 3)
    for v, (endo, epi) in (("lv", (b.lv_endo, b.lv_epi)),
                           ("rv", (b.rv_endo, b.rv_epi))):
        thin = [o - i for o, i in zip(epi, endo)]
        if min(thin) <= 0:
            axis = ("short", "long")[int(np.argmin(thin))] if v == "lv" else \
                "xyz"[int(np.argmin(thin))]
            raise GeometryError(f"biventricle.{v}_epi {tuple(epi)} must enclose "
                                f"biventricle.{v}_endo {tuple(endo)}: the wall is "
                                f"{min(thin):g} cm thick along {axis}")
    if not _real(b.rv_x):
        raise GeometryError(f"biventricle.rv_x must be an offset (cm), got {b.rv_x!r}")
    s = b.lv_epi[0]
    if not b.rv_x + b.rv_endo[0] > s:
        raise GeometryError(f"biventricle.rv_endo reaches x = {b.rv_x + b.rv_endo[0]:g}"
                            f" cm: the RV cavity must reach beyond the LV's epicardium at "
                            f"x = {s:g} cm")
    if not b.rv_x - b.rv_endo[0] > -s:
        raise GeometryError(f"biventricle.rv_endo reaches x = {b.rv_x - b.rv_endo[0]:g}"
                            f" cm: the RV cavity must not reach around the LV (its "
                            f"epicardium at x = {-s:g} cm)")
    if not b.rv_x - b.rv_epi[0] > -s:
        raise GeometryError(f"biventricle.rv_epi reaches x = {b.rv_x - b.rv_epi[0]:g}"
                            f" cm: the RV must not reach beyond the LV's epicardium on the "
                            f"septum's far side, x = {-s:g} cm")
    if not _real(b.base_z):
        raise GeometryError(f"biventricle.base_z must be a height (cm), got {b.base_z!r}")
    for name, top in (("lv_endo", b.lv_endo[1]), ("rv_endo", b.rv_endo[2])):
        if not -top < b.base_z < top:
            raise GeometryError(f"biventricle.base_z ({b.base_z:g} cm) must cut the "
                                f"{name[:2].upper()} cavity, between {-top:g} and {top:g} cm")
    if not (_real(b.h) and b.h > 0):
        raise GeometryError(f"biventricle.h must be a positive cell size (cm), "
                            f"got {b.h!r}")
    if b.h >= s:
        raise GeometryError(f"biventricle.h ({b.h:g} cm) must be smaller than the "
                            f"ventricle: the LV's short epicardial semi-axis is {s:g} cm")
    if isinstance(b.order, bool) or b.order not in (1, 2):
        raise GeometryError(f"biventricle.order must be 1 or 2, got {b.order!r}")
    _check_angles("biventricle", b.helix_deg)
