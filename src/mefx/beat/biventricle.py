"""The beat on a biventricle: both cavities of one solid in Regazzoni et al. 2020's closed
loop (:class:`~mefx.circulation.closed_loop.BiventricularLoop`), as a coupling of the one
coupled run (:class:`mefx.coupling.Simulation`).

:class:`BiventricleCoupling` is :class:`~mefx.beat.coupling.VentricleCoupling` with the
parts that assume one cavity replaced: the solid carries two follower pressures,
p_LV on ``lv_endocardium`` and p_RV on ``rv_endocardium``, and two cavity volumes, each
its endocardium closed by the base plane (:class:`~mefx.geometry.ventricle.CavityVolume`
with ``region``). Each mechanics step the loop finds (p_LV, p_RV) such that the solid's
two volumes are the loop's (its quasi-Newton over whole solid solves; no bordered Newton
for two cavities), then advances its ODEs (:class:`mefx.couplings.cavities.LoopCavities`,
the coupling's ``circuit``). Everything else — Land 2017 per EP step, T_a(F)
with the stretch rate in the solid's Newton, the feedbacks, D, the SAC — is
VentricleCoupling's own, inherited.

The beat starts filled: at t = 0 the solid under ``filling_kpa`` (p_LV, p_RV) in
:data:`~mefx.couplings.cavities.FILLING` increments, the loop's
V_LV, V_RV those of the solid, its atria at the same pressures (the package's default
state otherwise, sized to the LV's cavity: ``scale`` = V_LV,ref/120 mL).

Records: ``record`` (the LV's) and ``record_rv``, rows of :data:`mefx.io.names.RECORD`
(``cavity_pressure_kPa``, ``cavity_volume_mL``, ``arterial_pressure_kPa`` — aortic for
the LV, pulmonary artery for the RV —, ``outflow_mL_per_ms`` through the aortic or
pulmonary valve, ...), so :func:`mefx.beat.metrics.pv_metrics` reads each.
``reference_volumes``: each cavity's volume of the undeformed mesh (mL).
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np
from mpi4py import MPI

from mefx.beat.coupling import VentricleCoupling, _Built
from mefx.beat.setup import BeatSetup
from mefx.circulation import MMHG
from mefx.circulation.closed_loop import BiventricularLoop, LoopStep
from mefx.coupling import ElectroSetup
from mefx.couplings.cavities import FILLING, LoopCavities  # noqa: F401 (FILLING: its name here)
from mefx.geometry.biventricle import FACETS, Biventricle
from mefx.geometry.ventricle import CavityVolume, check_regions
from mefx.io import names as output_names
from mefx.stimulus import Box, Stimulus, Tagged

CAVITIES = ("lv", "rv")
HUMAN_LV_ML = 120.0
"""The LV volume the package's loop is sized for (its default V_LV 118.5 mL)."""


def biventricle_stimuli(setup: BeatSetup, biv: Biventricle) -> tuple[Stimulus, ...]:
    """``endocardium``: both endocardia's nodes at ``stimulus_ms``; ``wall-apex-to-base``:
    every node of the wall in bands of ``excite_band`` cm in z, each at ``stimulus_ms`` +
    (z_band − z_apex)/``excite_speed``, z_apex the lower of the two apices (as
    :func:`mefx.beat.setup.stimuli` on the LV)."""
    s = setup
    if s.excite == "endocardium":
        return tuple(Stimulus(Tagged(f"{c}_endocardium"), s.stimulus_ms, s.stimulus_duration,
                              s.stimulus_amplitude) for c in CAVITIES)
    z_apex, z_base = -max(biv.lv_epi[1], biv.rv_epi[2]), biv.base_z
    n = max(1, int(math.ceil((z_base - z_apex) / s.excite_band)))
    edges = np.linspace(z_apex - 1e-3, z_base + 1e-3, n + 1)
    big = 10 * (max(biv.lv_epi) + max(biv.rv_epi) + abs(biv.rv_x))
    return tuple(Stimulus(Box(-big, big, -big, big, float(lo), float(hi) - 1e-9),
                          s.stimulus_ms + float(lo - edges[0]) / s.excite_speed,
                          s.stimulus_duration, s.stimulus_amplitude)
                 for lo, hi in zip(edges[:-1], edges[1:]))


def default_loop(biv: Biventricle, filling_kpa: tuple[float, float], outdir,
                 scale: float | None = None, vessels=(), **options) -> BiventricularLoop:
    """The package's loop sized by ``scale`` (None: to the LV's cavity, V_LV,ref/120 mL),
    ``vessels`` ((side, name, value): the package's ``circulation[side][name]``, side
    ``SYS`` or ``PUL``, in its units, before scaling) set over its parameters, its atria at
    rest holding ``filling_kpa`` (the ventricles' pressures at t = 0), the pulmonary veins
    at the left atrium's pressure; ``options``: BiventricularLoop's keywords."""
    from circulation.base import remove_units
    from circulation.regazzoni2020 import Regazzoni2020

    p = remove_units(Regazzoni2020.default_parameters())
    for side, name, value in vessels:
        if name not in p["circulation"].get(side, {}):
            raise ValueError(f"vessels: no {side}.{name} in the loop's circulation")
        p["circulation"][side][name] = float(value)
    init = remove_units(Regazzoni2020.default_initial_conditions())
    k = biv.cavity_volume("lv") / HUMAN_LV_ML if scale is None else scale
    p_la, p_ra = (x / MMHG for x in filling_kpa)
    ch = p["chambers"]
    init["V_LA"] = ch["LA"]["V0"] + p_la / ch["LA"]["EB"]     # unscaled: the loop scales
    init["V_RA"] = ch["RA"]["V0"] + p_ra / ch["RA"]["EB"]
    init["p_VEN_PUL"] = p_la
    return BiventricularLoop(outdir, parameters=p, initial_state=init, scale=k, **options)


@dataclass(frozen=True)
class BiventricleSetup:
    """A beat on the biventricle, as a beat scenario with ``[mesh] kind = "biventricle"``
    builds it (:meth:`mefx.beat.config.BeatScenario.setup`): ``beat`` (the EP,
    contraction, solid, feedback and times; its ``ventricle``, ``circulation``,
    ``coupling`` and ``ep_refinement`` are not read), ``biventricle``, ``filling_kpa``
    (p_LV, p_RV at t = 0), and the loop's: ``loop_options`` ((name, value):
    BiventricularLoop's keywords), ``scale`` (the package's loop × scale; None: to the
    LV's cavity, V_LV/120 mL) and ``vessels`` ((side, name, value) of
    :func:`default_loop`). Reads as a BeatSetup where a beat does (``feedback``,
    ``duration``, ``dt_mech``, ``describe``); :meth:`build_coupling` is its coupling."""

    beat: BeatSetup
    biventricle: Biventricle = Biventricle()
    filling_kpa: tuple[float, float] = (8.0 * MMHG, 4.0 * MMHG)
    loop_options: tuple[tuple[str, float], ...] = ()
    scale: float | None = None
    vessels: tuple[tuple[str, str, float], ...] = ()

    def __post_init__(self):
        if not isinstance(self.beat, BeatSetup):
            raise ValueError(f"beat must be a BeatSetup, got {type(self.beat).__name__}")
        if not isinstance(self.biventricle, Biventricle):
            raise ValueError(f"biventricle must be a Biventricle, got "
                             f"{type(self.biventricle).__name__}")

    def __getattr__(self, name):           # dt, duration, dt_mech, feedback, ...: the beat's
        if name.startswith("__") or name == "beat":
            raise AttributeError(name)
        return getattr(self.beat, name)

    def with_feedback(self, feedback: str) -> "BiventricleSetup":
        from dataclasses import replace

        return replace(self, beat=replace(self.beat, feedback=feedback))

    def options(self) -> dict:
        """:func:`default_loop`'s keywords: ``loop_options``, ``scale``, ``vessels``."""
        return {**dict(self.loop_options), "scale": self.scale, "vessels": self.vessels}

    def build_coupling(self, comm: MPI.Comm = MPI.COMM_WORLD,
                       progress: Callable[[str], None] | None = None) -> "BiventricleCoupling":
        return BiventricleCoupling(self.beat, self.biventricle, filling_kpa=self.filling_kpa,
                                   comm=comm, progress=progress, loop_options=self.options())

    def describe(self) -> dict:
        """BeatSetup's, with the biventricle and the loop for the ventricle and the
        Windkessel (what a checkpoint's fingerprint and the summary hold)."""
        d = self.beat.describe()
        for key in ("ventricle", "circulation", "coupling", "ep_refinement", "p_arterial0_kPa"):
            d.pop(key, None)
        d["biventricle"] = asdict(self.biventricle)
        d["circulation"] = {"kind": "regazzoni2020-biventricular", "scale": self.scale,
                            "filling_kPa": list(self.filling_kpa),
                            **{k: v for k, v in self.loop_options},
                            "vessels": {f"{a}.{b}": v for a, b, v in self.vessels}}
        return d


class BiventricleCoupling(VentricleCoupling):
    """The beat of ``setup`` (its EP, contraction, solid, feedback and times; its
    ``ventricle``, ``circulation`` and ``coupling`` are not read) on ``biventricle``, in
    ``loop`` (None: :func:`default_loop` with ``loop_options``, BiventricularLoop's
    keywords: ``volume_rtol``, ``substep_ms``, ...). Build it, then ``Simulation(coupling.
    electro_setup(), comm, coupling=coupling)``. ``ep_refinement`` must be 0 (the fibres
    live on the biventricle's own mesh). Public state as VentricleCoupling's, with
    ``record`` the LV's, ``record_rv``, ``cavities`` ({"lv", "rv"}: CavityVolume),
    ``reference_volumes``, ``loop`` and ``circ_state`` (the loop's last
    :class:`~mefx.circulation.closed_loop.LoopStep`)."""

    label = "biv-beat"

    scheme = "biventricle-beat"

    def __init__(self, setup: BeatSetup, biventricle: Biventricle,
                 loop: BiventricularLoop | None = None,
                 filling_kpa: tuple[float, float] = (8.0 * MMHG, 4.0 * MMHG),
                 comm: MPI.Comm = MPI.COMM_WORLD,
                 progress: Callable[[str], None] | None = None,
                 loop_options: dict | None = None):
        if not isinstance(biventricle, Biventricle):
            raise ValueError(f"biventricle must be a mefx.geometry.biventricle.Biventricle, "
                             f"got {type(biventricle).__name__}")
        if setup.ep_refinement != 0:
            raise ValueError(f"beat.ep_refinement must be 0 on a biventricle (its fibres live "
                             f"on its own mesh), got {setup.ep_refinement}")
        if not (isinstance(filling_kpa, (tuple, list)) and len(filling_kpa) == 2
                and all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0
                        for x in filling_kpa)):
            raise ValueError(f"filling_kpa must be (p_LV, p_RV) >= 0 kPa, got {filling_kpa!r}")
        self.setup, self.comm, self.progress = setup, comm, progress
        self.biventricle, self.filling_kpa = biventricle, tuple(map(float, filling_kpa))
        if loop is None:
            self._loop_dir = tempfile.TemporaryDirectory(prefix="mefx-biv-loop-")
            loop = default_loop(biventricle, self.filling_kpa, self._loop_dir.name,
                                **(loop_options or {}))
        self.loop = loop
        self.circulation = loop
        domain = biventricle.domain(comm)
        check_regions(domain, FACETS)
        self._build(domain, biventricle.fibres(domain), [f"{c}_endocardium" for c in CAVITIES],
                    0)
        self.cavities = {c: CavityVolume(domain, self.solid.u, region=f"{c}_endocardium")
                         for c in CAVITIES}
        self.reference_volumes = {c: CavityVolume(domain, region=f"{c}_endocardium")()
                                  for c in CAVITIES}
        self.cavity = self.cavities["lv"]
        self.circuit = LoopCavities(self._solver, self.cavities, loop, self.filling_kpa,
                                    setup.dt_mech)
        self.record_rv: list[dict] = []

    def electro_setup(self) -> ElectroSetup:
        s = self.setup
        return ElectroSetup(geometry=_Built(self.meshes.ep_domain), ionic=self.ionic,
                            diffusion=self.D, dt=s.dt,
                            stimuli=biventricle_stimuli(s, self.biventricle))

    def attach(self, sim) -> None:
        super().attach(sim)               # the loop's t = 0: LoopCavities.initial_state
        self.record_rv = [self._row_of(self.circ_state, 1)]

    def _stop(self, kind: str, message: str):
        stop = super()._stop(kind, message)
        if self.circ_state is not None:
            stop.phase = self.circ_state.phase[0]
        return stop

    # -- after each EP step (VentricleCoupling.update, with both cavities) -------------
    def _record(self, state) -> bool:
        self.record.append(self._row_of(state, 0))
        self.record_rv.append(self._row_of(state, 1))
        return (self.record[-1]["phase"] != self.record[-2]["phase"]
                or self.record_rv[-1]["phase"] != self.record_rv[-2]["phase"])

    def _progress_line(self, state) -> str:
        (pl, pr), (vl, vr) = state.pressure, state.volume
        return (f"{self.label} {self.setup.feedback}: t = {state.t:6.1f} ms  LV "
                f"{state.phase[0]:<22} {pl / MMHG:5.1f} mmHg {vl:7.3f} mL | RV "
                f"{state.phase[1]:<22} {pr / MMHG:5.1f} mmHg {vr:7.3f} mL  T_a max "
                f"{self.record[-1]['T_a_max']:.1f} kPa")

    def _row(self, state) -> dict:
        return self._row_of(state, 0)

    def _row_of(self, state: LoopStep, k: int) -> dict:
        row = super()._row(_Cavity(state, k))
        row["phase"] = state.phase[k]
        return row

    # -- checkpoints and the summary -------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """VentricleCoupling's, its ``circulation`` the loop's (ODE state, pressures, phases,
        the carried compliance) and the last step, with the RV's record."""
        state = super().checkpoint_state()           # asdict(LoopStep) as "circulation"
        state["circulation"] = {"step": state["circulation"],
                                "loop": self.loop.checkpoint_state()}
        state["record_rv"] = list(self.record_rv)
        return state

    def _restore_circulation(self, state: dict) -> None:
        """The loop (its ODE state, pressures, phases, carried compliance), its last step
        and the RV's record."""
        circ = state["circulation"]
        step = dict(circ["step"])
        for key in ("pressure", "volume", "phase", "p_arterial"):
            step[key] = tuple(step[key])
        self.circ_state = LoopStep(**step)
        self.loop.restore_state(circ["loop"])
        self.record_rv = [output_names.upgraded(r, output_names.RECORD)
                          for r in state["record_rv"]]

    def summary(self) -> dict:
        """Both records, each cavity's pressure-volume metrics (:func:`mefx.beat.metrics.
        pv_metrics`), the reference volumes, the solver's counts and times."""
        from mefx.beat.metrics import pv_metrics

        d = self.setup.describe()
        for key in ("ventricle", "circulation", "coupling", "ep_refinement"):
            d.pop(key, None)
        d["biventricle"] = asdict(self.biventricle)
        d["circulation"] = {"kind": "regazzoni2020-biventricular", "scale": self.loop.scale,
                            "filling_kPa": list(self.filling_kpa)}
        return {"scheme": self.scheme, "setup": d, "record": self.record,
                "records": {"lv": self.record, "rv": self.record_rv},
                "pv": {"lv": pv_metrics(self.record), "rv": pv_metrics(self.record_rv)},
                "reference_volumes_mL": dict(self.reference_volumes),
                "mechanics_steps": len(self.record) - 1, "solid_solves": self.solves,
                "newton_iterations": self.newton_iterations, "cuts": self.cuts,
                "split_s": dict(self.timings), "solid_dofs": self.solid.dofs}

    def close(self) -> None:
        super().close()
        if getattr(self, "_loop_dir", None) is not None:
            self._loop_dir.cleanup()


class _Cavity:
    """One cavity of a LoopStep as the one-cavity state VentricleCoupling._row reads."""

    def __init__(self, step: LoopStep, k: int):
        self.t, self.phase = step.t, step.phase[k]
        self.pressure, self.volume = step.pressure[k], step.volume[k]
        self.p_arterial = step.p_arterial[k]
        q = step.flows["Q_AV" if k == 0 else "Q_PV"]
        self.flow = q / 1000.0                      # mL/s -> mL/ms

