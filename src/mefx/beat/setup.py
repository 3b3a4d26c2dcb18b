"""One beat's configuration (:class:`BeatSetup`): the ventricle, the EP, the contraction,
the solid, the circulation and the feedback, in ms, cm, kPa and mL; and where the beat is
excited (:func:`stimuli`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from mefx.circulation import MMHG, Circulation, Windkessel
from mefx.diffusion import StressAssistedDiffusion
from mefx.geometry.ventricle import LeftVentricle
from mefx.geometry.ventricle_file import VentricleFile
from mefx.solid import HolzapfelOgden, SolverPolicy
from mefx.stimulus import Box, Stimulus, Tagged
from mefx.tissue import Tissue

FEEDBACKS = ("none", "geometric", "sad", "sac", "sad+sac")
SUPPORTS = ("fixed-base", "springs")
EXCITATIONS = ("endocardium", "wall-apex-to-base")
COUPLINGS = ("monolithic", "secant")
CONTRACTIONS = ("land-implicit", "land-no-rate")
TP06 = "tentusscher-panfilov-2006-epi"

PAPER_TA_PEAK = 9.58
"""k_Ta, the peak of the paper's nondimensional T_a (mefx.mef.ActiveTension)."""
TA_REFERENCE_KPA = 60.0
"""The T_a (kPa) that the paper's peak T_a stands for when its SAD coefficients are carried
to the ventricle in kPa (``BeatSetup.sad``): one paper stress unit = 60/9.58 kPa."""


def _number(v) -> bool:
    """A finite real number (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def default_circulation(ventricle: LeftVentricle | VentricleFile,
                        filling_ms: float) -> Circulation:
    """The human Windkessel defaults scaled to the ventricle's cavity (ratio V0/120 mL:
    the same pressures), p_ed 8 mmHg, p_atrial 6 mmHg."""
    return Circulation(Windkessel().scaled(ventricle.cavity_volume() / 120.0),
                       filling_ms=filling_ms, volume_rtol=5e-7)


@dataclass(frozen=True)
class BeatSetup:
    """One beat. Times in ms, lengths in cm, stresses and pressures in kPa, volumes in mL.

    ``mech_every`` N: the solid every N EP steps (Δt_mech = N ``dt``).
    ``stimulus_ms``: when the endocardium is excited (after the filling ramp; the beat
    runs to ``duration``). ``material``: Holzapfel–Ogden with the parameters of Holzapfel &
    Ogden 2009, Table 1 (kPa) by default. ``supports``: ``fixed-base`` (u = 0 on the base:
    the base stays planar, so the cavity volume closed by it is exact) or ``springs``
    (``spring_kpa_per_cm`` on the base, all components, and normal-only on the
    epicardium). ``sad_d1``, ``sad_d2``: D1 (cm²/ms per kPa) and D2 (per kPa²) of the
    ``sad`` feedbacks; by default the paper's case-B ratios D1/D0 = −0.075 and D2/D0 =
    0.01 per paper stress unit, one unit taken as ``TA_REFERENCE_KPA``/``PAPER_TA_PEAK``
    kPa, with D0 the tissue's cross-fibre D. ``gs``: the SAC's G_s (the paper's case C/D
    0.125 /ms) on TP06's potential mapped onto [0, 1] by ``potential_range`` (mV).
    ``p_arterial``: the Windkessel's pressure at the start (kPa). ``contraction``:
    ``land-implicit`` (λ and its rate: the distortions ζ_s, ζ_w of Land 2017 solved with the
    solid, ζ(λ) = ζⁿ e^(−cΔt_mech) + A (λ − λⁿ)(1 − e^(−cΔt_mech))/(cΔt_mech) inside
    T_a(λ) = h(λ) T_ref/r_s ((1 + ζ_s) XS + ζ_w XW) in the solid's residual; module
    docstring) or ``land-no-rate`` (λ only). The rate taken explicitly instead (the last
    step's difference quotient fed to the EP-rate steps) made T_a oscillate between
    mechanics steps (max T_a 3.0, 0.8, 31, 1.2, 55, 2.4, 68.5 kPa on consecutive steps at
    Δt_mech = 2 ms, h = 0.4 cm) and is gone.
    ``coupling``: ``monolithic`` (the cavity pressure an unknown of the solid's Newton, one
    solve per step) or ``secant`` (the circulation's secant over whole solid solves).
    ``ep_refinement``: the EP on the solid's mesh refined uniformly this many times (8^r
    times the cells; :mod:`mefx.beat.meshes`), 0 the one mesh of both."""

    ventricle: LeftVentricle | VentricleFile = LeftVentricle(h=0.3)
    feedback: str = "none"
    ionic_model: str = TP06
    tissue: Tissue = Tissue()
    material: object = field(default_factory=HolzapfelOgden)
    supports: str = "fixed-base"
    spring_kpa_per_cm: float = 10.0
    dt: float = 0.05
    mech_every: int = 20
    duration: float = 800.0
    stimulus_ms: float = 100.0
    stimulus_amplitude: float = 50.0          # mV/ms for 2 ms on the endocardial nodes
    stimulus_duration: float = 2.0
    excite: str = "endocardium"
    excite_speed: float = 0.05                # cm/ms, wall-apex-to-base
    excite_band: float = 0.2                  # cm
    circulation: Circulation | None = None    # None: default_circulation(ventricle, stimulus_ms)
    p_arterial: float = 80.0 * MMHG
    sad_d1: float | None = None
    sad_d2: float | None = None
    gs: float = 0.125
    potential_range: tuple[float, float] = (-85.23, 40.0)
    contraction_parameters: tuple[tuple[str, float], ...] = ()
    contraction: str = "land-implicit"
    coupling: str = "monolithic"
    policy: SolverPolicy = SolverPolicy(rtol=1e-8, reference_scale=True, modified_max_it=4,
                                        quadrature_degree=4, max_cuts=10)
    progress_every_ms: float = 50.0
    ep_refinement: int = 0

    def __post_init__(self):
        if self.feedback not in FEEDBACKS:
            raise ValueError(f"beat.feedback must be one of {FEEDBACKS}, got {self.feedback!r}")
        if self.supports not in SUPPORTS:
            raise ValueError(f"beat.supports must be one of {SUPPORTS}, got {self.supports!r}")
        if self.excite not in EXCITATIONS:
            raise ValueError(f"beat.excite must be one of {EXCITATIONS}, got {self.excite!r}")
        if self.coupling not in COUPLINGS:
            raise ValueError(f"beat.coupling must be one of {COUPLINGS}, got {self.coupling!r}")
        if self.contraction not in CONTRACTIONS:
            raise ValueError(f"beat.contraction must be one of {CONTRACTIONS}, "
                             f"got {self.contraction!r}")
        if not (isinstance(self.mech_every, int) and self.mech_every >= 1):
            raise ValueError(f"beat.mech_every must be an integer >= 1, got {self.mech_every!r}")
        for name in ("dt", "duration", "spring_kpa_per_cm", "stimulus_duration"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"beat.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.stimulus_ms < self.duration:
            raise ValueError(f"beat.stimulus_ms must lie in [0, duration), got {self.stimulus_ms}")
        steps = self.duration / (self.dt * self.mech_every)
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"beat.duration ({self.duration:g} ms) must be a whole number of "
                             f"mechanics steps ({self.dt * self.mech_every:g} ms)")
        if not self.gs >= 0:
            raise ValueError(f"beat.gs must be >= 0, got {self.gs}")
        r = self.ep_refinement
        if not (isinstance(r, int) and not isinstance(r, bool) and 0 <= r <= 3):
            raise ValueError(f"beat.ep_refinement must be an integer from 0 to 3, got {r!r}")
        self._check_objects()

    def _check_objects(self) -> None:
        """The fields that hold objects or numbers read only once the beat runs: refused
        here, naming the field, instead of failing later inside ``Beat.run``."""
        from mefx.cells.ode import CellModelError, resolve

        if self.circulation is not None and not isinstance(self.circulation, Circulation):
            hint = (" (a Windkessel is the load inside one: Circulation(windkessel=...))"
                    if isinstance(self.circulation, Windkessel) else "")
            raise ValueError(f"beat.circulation must be a mefx.circulation.Circulation or "
                             f"None, got {type(self.circulation).__name__}{hint}")
        for name, kind in (("ventricle", (LeftVentricle, VentricleFile)), ("tissue", Tissue),
                           ("policy", SolverPolicy)):
            if not isinstance(getattr(self, name), kind):
                kinds = kind if isinstance(kind, tuple) else (kind,)
                names = " or ".join(k.__name__ for k in kinds)
                raise ValueError(f"beat.{name} must be a {names}, got "
                                 f"{type(getattr(self, name)).__name__}")
        if isinstance(self.ventricle, VentricleFile) and self.excite != "endocardium":
            raise ValueError(f"beat.excite: {self.excite!r} needs the lv-ellipsoid's apex and "
                             "base; a ventricle from a file is excited on its endocardium")
        if not callable(getattr(self.material, "strain_energy", None)):
            raise ValueError(f"beat.material must be a material of mefx.solid (a strain_energy), "
                             f"got {type(self.material).__name__}")
        for name in ("excite_speed", "excite_band", "progress_every_ms"):
            if not (_number(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"beat.{name} must be > 0, got {getattr(self, name)!r}")
        if not (_number(self.stimulus_amplitude) and self.stimulus_amplitude >= 0):
            raise ValueError(f"beat.stimulus_amplitude must be >= 0, got "
                             f"{self.stimulus_amplitude!r}")
        for name in ("p_arterial", "sad_d1", "sad_d2"):
            v = getattr(self, name)
            if not (_number(v) or (v is None and name != "p_arterial")):
                raise ValueError(f"beat.{name} must be a finite number, got {v!r}")
        lo_hi = self.potential_range
        if not (isinstance(lo_hi, (tuple, list)) and len(lo_hi) == 2 and all(map(_number, lo_hi))
                and lo_hi[0] < lo_hi[1]):
            raise ValueError(f"beat.potential_range must be (low, high) mV with low < high, "
                             f"got {lo_hi!r}")
        pairs = self.contraction_parameters
        if not (isinstance(pairs, tuple) and all(
                isinstance(p, tuple) and len(p) == 2 and isinstance(p[0], str) and _number(p[1])
                for p in pairs)):
            raise ValueError(f"beat.contraction_parameters must be ((name, value), ...), "
                             f"got {pairs!r}")
        try:
            resolve(self.ionic_model)
        except CellModelError as e:
            raise ValueError(f"beat.ionic_model: {e}") from None

    @property
    def dt_mech(self) -> float:
        return self.dt * self.mech_every

    @property
    def implicit_rate(self) -> bool:
        return self.contraction == "land-implicit"

    @property
    def sees_solid(self) -> bool:
        return self.feedback != "none"

    @property
    def has_sad(self) -> bool:
        return "sad" in self.feedback

    @property
    def has_sac(self) -> bool:
        return "sac" in self.feedback

    def sad(self) -> StressAssistedDiffusion:
        """The tissue's D (cross-fibre d_t, along the fibres d_l) with this feedback's
        stress terms."""
        d_t, d_l = self.tissue.d_t, self.tissue.d_l
        unit = TA_REFERENCE_KPA / PAPER_TA_PEAK
        d1 = self.sad_d1 if self.sad_d1 is not None else -0.075 * d_t / unit
        d2 = self.sad_d2 if self.sad_d2 is not None else 0.01 * d_t / unit ** 2
        if not self.has_sad:
            d1 = d2 = 0.0
        return StressAssistedDiffusion(d0=d_t, d1=d1, d2=d2, d_fibre=d_l)

    def circ(self) -> Circulation:
        return self.circulation or default_circulation(self.ventricle, self.stimulus_ms)

    def describe(self) -> dict:
        s = self.sad()
        return {"feedback": self.feedback, "ventricle": asdict(self.ventricle),
                "material": {"name": type(self.material).__name__, **asdict(self.material),
                             "source": "Holzapfel & Ogden 2009, Table 1" if
                             isinstance(self.material, HolzapfelOgden) else None},
                "active_stress": "fibre (T_a f0 (x) f0)", "supports": self.supports,
                "spring_kpa_per_cm": self.spring_kpa_per_cm if self.supports == "springs" else None,
                "dt_ms": self.dt, "mech_every": self.mech_every, "dt_mech_ms": self.dt_mech,
                "duration_ms": self.duration, "stimulus_ms": self.stimulus_ms,
                "excite": self.excite, "ionic_model": self.ionic_model,
                "D_t": s.d0, "D_l": s.d_fibre, "D1": s.d1, "D2": s.d2,
                "G_s": self.gs if self.has_sac else 0.0, "contraction": self.contraction,
                "coupling": self.coupling, "ep_refinement": self.ep_refinement,
                "circulation": {**asdict(self.circ())}, "p_arterial0_kPa": self.p_arterial}


def stimuli(setup: BeatSetup) -> tuple[Stimulus, ...]:
    """``endocardium``: the endocardium's nodes at ``stimulus_ms``; ``wall-apex-to-base``:
    every node of the wall, in bands of ``excite_band`` cm in z, each at ``stimulus_ms`` +
    (z_band − z_apex)/``excite_speed`` (for meshes too coarse for the wave to cross the
    wall: the activation is then prescribed, not propagated)."""
    s = setup
    if s.excite == "endocardium":
        return (Stimulus(Tagged("endocardium"), s.stimulus_ms, s.stimulus_duration,
                         s.stimulus_amplitude),)
    z_apex, z_base = -s.ventricle.epi[1], s.ventricle.base_z
    n = max(1, int(math.ceil((z_base - z_apex) / s.excite_band)))
    edges = np.linspace(z_apex - 1e-3, z_base + 1e-3, n + 1)
    big = 10 * max(s.ventricle.epi)
    return tuple(Stimulus(Box(-big, big, -big, big, float(lo), float(hi) - 1e-9),
                          s.stimulus_ms + float(lo - edges[0]) / s.excite_speed,
                          s.stimulus_duration, s.stimulus_amplitude)
                 for lo, hi in zip(edges[:-1], edges[1:]))


def with_feedback(setup: BeatSetup, feedback: str) -> BeatSetup:
    return replace(setup, feedback=feedback)
