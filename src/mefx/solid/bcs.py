"""Boundary conditions of the solid on named regions of the Domain (:mod:`mefx.geometry`),
each scaled by a load factor: the solid's own (``Solid.set_load(s)``, the one parameter of
the paper's load path) or, at a time t, its time law (``Solid.set_time(t)``; ``law`` None:
the factor 1 at every t).

- :class:`Fixed`          u_c = 0 on the region (every component, or those listed);
- :class:`Displacement`   u_c = factor × value_c (mesh units; None leaves c free);
- :class:`Traction`       a dead traction factor × t̄ per reference area (``vector``) or
                          factor × t_N N along the outward reference normal (``normal``);
- :class:`Pressure`       a follower pressure factor × π on the deformed surface, against
                          its outward normal (Nanson: n da = J F⁻ᵀ N dA): a cavity pressure
                          on the endocardium pushes the wall out of the cavity;
- :class:`Spring`         a linear spring (Robin): traction −k u per reference area, or
                          −k (u·N) N with ``normal_only`` (k in stress units per length;
                          the usual epicardium / base support of ventricle models), with a
                          damper c: −(k u + c u̇), −(k u·N + c u̇·N) N (a dynamic solid,
                          :mod:`mefx.solid.dynamics`). Not scaled by the load factor.
"""

from __future__ import annotations

from dataclasses import dataclass

from mefx.checks import finite, is_real, name, nonnegative
from mefx.loading import TimeLaw


def _law(owner: str, law) -> None:
    if law is not None and not isinstance(law, TimeLaw):
        raise ValueError(f"{owner}.law must be a TimeLaw or None (got {type(law).__name__})")


def _vector(owner: str, field: str, values, free: bool = False) -> None:
    """1 to 3 finite entries (``free``: None entries allowed, the component left free)."""
    if not (isinstance(values, (tuple, list)) and 1 <= len(values) <= 3):
        raise ValueError(f"{owner}.{field} must be 1 to 3 components (got {values!r})")
    for k, v in enumerate(values):
        if not (free and v is None):
            finite(owner, f"{field}[{k}]", v)


def _components(values, what: str) -> None:
    if values is not None and (len(values) == 0 or len(set(values)) != len(values)
                               or any(c not in (0, 1, 2) for c in values)):
        raise ValueError(f"{what}: components must be distinct among 0, 1, 2, got {values}")


@dataclass(frozen=True)
class Fixed:
    """u = 0 on ``region`` (every component, or only those in ``components``)."""

    region: str
    components: tuple[int, ...] | None = None

    def __post_init__(self):
        name("Fixed", "region", self.region)
        _components(self.components, f"fixed {self.region!r}")

    law = None
    loaded = False


@dataclass(frozen=True)
class Displacement:
    """u_c = factor × ``value[c]`` on ``region`` (mesh units); a None entry is left free."""

    region: str
    value: tuple[float | None, ...]
    law: TimeLaw | None = None
    loaded = True

    def __post_init__(self):
        name("Displacement", "region", self.region)
        _vector("Displacement", "value", self.value, free=True)
        _law("Displacement", self.law)
        if all(v is None for v in self.value):
            raise ValueError(f"displacement on {self.region!r} prescribes no component")


@dataclass(frozen=True)
class Traction:
    """A dead traction on ``region``: factor × ``vector`` (per reference area) or factor ×
    ``normal`` × N (N the outward reference normal); exactly one of the two."""

    region: str
    vector: tuple[float, ...] | None = None
    normal: float | None = None
    law: TimeLaw | None = None
    loaded = True

    def __post_init__(self):
        name("Traction", "region", self.region)
        if (self.vector is None) == (self.normal is None):
            raise ValueError(f"traction on {self.region!r}: give exactly one of vector, normal")
        if self.vector is not None:
            _vector("Traction", "vector", self.vector)
        else:
            finite("Traction", "normal", self.normal)
        _law("Traction", self.law)


@dataclass(frozen=True)
class Pressure:
    """A follower pressure factor × ``value`` on ``region`` (stress units), against the
    deformed outward normal of the solid. Any finite value: a negative one pulls."""

    region: str
    value: float
    law: TimeLaw | None = None
    loaded = True

    def __post_init__(self):
        name("Pressure", "region", self.region)
        finite("Pressure", "value", self.value)
        _law("Pressure", self.law)


@dataclass(frozen=True)
class Spring:
    """Traction −(``stiffness`` u + ``damping`` u̇) on ``region`` (or, with
    ``normal_only``, −(stiffness u·N + damping u̇·N) N: no tangential traction); stiffness
    in stress units per length, damping in stress·time per length (0: a plain spring; > 0
    needs a dynamic solid for u̇); neither scaled by the load factor."""

    region: str
    stiffness: float
    normal_only: bool = False
    damping: float = 0.0
    law = None
    loaded = False

    def __post_init__(self):
        name("Spring", "region", self.region)
        if not (is_real(self.stiffness) and self.stiffness > 0):
            raise ValueError(f"spring on {self.region!r}: stiffness must be > 0, got {self.stiffness}")
        finite("Spring", "stiffness", self.stiffness)
        if not isinstance(self.normal_only, bool):
            raise ValueError(f"Spring.normal_only must be true or false (got {self.normal_only!r})")
        nonnegative("Spring", "damping", self.damping)


BC_KINDS = {"fixed": Fixed, "displacement": Displacement, "traction": Traction,
            "pressure": Pressure, "spring": Spring}
DIRICHLET = (Fixed, Displacement)


def common_law(bcs) -> TimeLaw | None:
    """The one time law of the loaded conditions (None when there are none); ValueError
    when they differ (then the state is not a function of one load factor)."""
    laws = {bc.law or TimeLaw() for bc in bcs if bc.loaded}
    if len(laws) > 1:
        raise ValueError("the loaded boundary conditions follow different time laws")
    return next(iter(laws), None)
