"""One name per quantity in every output (issue 31): the convention, held here once.

Every writer — ``fields.bp`` (and ``fields-<k>ms.bp``), the beat's ``beat.bp``, ``final.npz``,
``activation.npz``, ``maps.npz``/``maps.bp``, ``state.npz``/``state.bp`` of ``mefx static``,
the CSVs, the beat's record (``Beat.run``'s ``record``, each case's result in ``mefx
reproduce lv-beat``), the ``series`` of the ``spiral_tips`` and ``scroll_filaments``
summaries, the beat's ``epicardium.npz`` and the experiments' ``V_at_<t>ms.npz`` —
names what it writes from :data:`QUANTITIES`, and the table in
``docs/outputs.rst`` is :func:`rst_table` (a test checks it is current; ``python -m
mefx.io.names`` prints it). Names in angle brackets stand for a family: the cell model's
own state names, the electrodes the scenario names and the leads made from them.

The potential is ``V`` whatever the cell model calls it in its equations (Fenton–Karma's
``u``): nondimensional (rest 0, peak about 1) for Fenton–Karma and the other
nondimensional models, mV for ten Tusscher–Panfilov and models in mV. ``u`` is the
displacement. Internal checkpoint keys keep their old names (``u`` for the potential), so
older checkpoints resume. Stored outputs written before a rename are read through
:func:`read` (one value) and :func:`upgraded` (a whole row), which know the old names
(:data:`OLD_NAMES`).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Quantity:
    """A name as the outputs use it: what it is, its unit, and the files that hold it."""

    name: str
    meaning: str
    unit: str
    files: tuple[str, ...]


POTENTIAL = "V"
DISPLACEMENT = "u"
STATE = "<state>"
ELECTRODE = "<electrode>"
LEAD = "<lead>"

RECORD = "beat record"
"""A row of the beat's record, one per mechanics step (``Beat.run``'s ``record``)."""
TIPS_SERIES = "spiral_tips series"
FILAMENTS_SERIES = "scroll_filaments series"
"""The ``series`` of the ``spiral_tips``/``scroll_filaments`` entries of summary.json."""
EPICARDIUM = "epicardium.npz"
SNAPSHOT = "V_at_<t>ms.npz"
"""A nodal snapshot of the experiments (:mod:`mefx.experiments.snapshots`)."""

_RUN = ("fields.bp", "final.npz")
_BEAT = ("beat.bp",)
_SERIES = (TIPS_SERIES, FILAMENTS_SERIES)

QUANTITIES: tuple[Quantity, ...] = (
    Quantity(POTENTIAL, "transmembrane potential", "1 (Fenton–Karma) or mV (TP06)",
             (*_RUN, *_BEAT, SNAPSHOT)),
    Quantity(STATE, "the cell model's other states by its names (FK: v, w)", "the model's",
             _RUN),
    Quantity(DISPLACEMENT, "displacement, x = X + u(X)", "cm", ("fields.bp", *_BEAT, "state.bp",
                                                               "state.npz")),
    Quantity("T_a", "active tension", "kPa (slab: stress units of c1, c2)", (*_RUN, *_BEAT)),
    Quantity("lambda", "fibre stretch abs(F f0)", "1", (*_RUN, *_BEAT, "state.bp", "state.npz")),
    Quantity("J", "volume ratio det F", "1", ("fields.bp", "state.bp", "state.npz")),
    Quantity("p", "the solid's pressure (incompressibility's multiplier; 0 where none)",
             "stress units", ("fields.bp",)),
    Quantity("sigma_ff", "Cauchy stress along the deformed fibre, f·σf", "kPa", _BEAT),
    Quantity("sigma_xx", "Cauchy stress, xx component", "stress units", ("state.bp", "state.npz")),
    Quantity("sigma_xy", "Cauchy stress, xy component", "stress units", ("state.bp", "state.npz")),
    Quantity("sigma_yy", "Cauchy stress, yy component", "stress units", ("state.bp", "state.npz")),
    Quantity("D_min_eigenvalue", "smallest eigenvalue of the EP's diffusion tensor D (reference "
             "frame)", "cm²/ms", ("fields.bp",)),
    Quantity("D_max_eigenvalue", "largest eigenvalue of D", "cm²/ms", ("fields.bp",)),
    Quantity("d_min_eigenvalue", "smallest eigenvalue of the deformed tissue's diffusion d",
             "cm²/ms", ("state.bp", "state.npz")),
    Quantity("f0", "fibre direction (reference)", "1", ("fibres.bp", "fields.bp")),
    Quantity("s0", "sheet direction (reference)", "1", ("fibres.bp", "fields.bp")),
    Quantity("n0", "sheet-normal direction (reference)", "1", ("fibres.bp", "fields.bp")),
    Quantity("activation_ms", "activation time (upward crossing of the threshold)", "ms",
             ("activation.npz", "maps.npz", "maps.bp", EPICARDIUM)),
    Quantity("repolarisation_ms", "90 % repolarisation time", "ms", ("maps.npz", "maps.bp")),
    Quantity("apd90_ms", "APD90", "ms", ("maps.npz", "maps.bp")),
    Quantity("apd_ms", "APD at the fixed threshold", "ms", ("maps.npz", "maps.bp")),
    Quantity("coords", "node positions X on the reference mesh", "cm",
             ("final.npz", "activation.npz", "maps.npz", "state.npz", EPICARDIUM, SNAPSHOT)),
    Quantity("deformed_coords", "node positions x = X + u (None without mechanics)", "cm",
             ("final.npz", "activation.npz")),
    Quantity("cells", "the mesh's cells as node indices", "—",
             ("activation.npz", "maps.npz", "state.npz")),
    Quantity("deformed_coords_end", "node positions x = X + u at the end of the beat", "cm",
             (EPICARDIUM,)),
    Quantity("deformed_coords_end_systole", "node positions x = X + u at end-systole (NaN "
             "where not known)", "cm", (EPICARDIUM,)),
    Quantity("triangles", "the epicardium's triangles as node indices (the maps' order)", "—",
             (EPICARDIUM,)),
    Quantity("t_end_ms", "the time of the beat's end", "ms", (EPICARDIUM,)),
    Quantity("t_end_systole_ms", "the time of end-systole (NaN where the beat did not eject)",
             "ms", (EPICARDIUM,)),
    Quantity("t_ms", "time", "ms", ("final.npz", "ecg.csv", "tips.csv", "filaments.csv",
                                     RECORD, *_SERIES, SNAPSHOT)),
    Quantity("phase", "the circulation's phase: filling, isovolumic contraction, ejection, "
             "isovolumic relaxation", "—", (RECORD,)),
    Quantity("cavity_pressure_kPa", "the ventricle's cavity pressure", "kPa", (RECORD,)),
    Quantity("cavity_volume_mL", "the ventricle's cavity volume", "mL", (RECORD,)),
    Quantity("arterial_pressure_kPa", "the Windkessel's arterial pressure", "kPa", (RECORD,)),
    Quantity("outflow_mL_per_ms", "the outflow over the step: the cavity volume it lost over Δt",
             "mL/ms", (RECORD,)),
    Quantity("solves", "solid solves so far", "—", (RECORD,)),
    Quantity("newton_iterations", "the solid's Newton iterations so far", "—", (RECORD,)),
    Quantity("lambda_min", "the smallest fibre stretch over the solid's nodes", "1", (RECORD,)),
    Quantity("lambda_max", "the largest fibre stretch over the solid's nodes", "1", (RECORD,)),
    Quantity("T_a_max", "the largest active tension over the solid's nodes", "kPa", (RECORD,)),
    Quantity("V_max", "the largest potential over the nodes", "the potential's",
             (RECORD, *_SERIES)),
    Quantity("tips", "spiral tips (after clustering)", "—", (TIPS_SERIES,)),
    Quantity("tips_raw", "spiral tips before clustering", "—", (TIPS_SERIES,)),
    Quantity("filaments", "scroll-wave filaments", "—", (FILAMENTS_SERIES,)),
    Quantity(ELECTRODE, "pseudo-ECG at a named electrode", "the potential's", ("ecg.csv",)),
    Quantity(LEAD, "a lead: lead I, II, III, aVR, aVL, aVF (and V1–V6 − W)", "the potential's",
             ("ecg.csv",)),
    Quantity("x", "tip position (deformed), x", "cm", ("tips.csv",)),
    Quantity("y", "tip position (deformed), y", "cm", ("tips.csv",)),
    Quantity("X", "tip position (reference), X", "cm", ("tips.csv",)),
    Quantity("Y", "tip position (reference), Y", "cm", ("tips.csv",)),
    Quantity("tip_id", "the tip's trajectory", "—", ("tips.csv",)),
    Quantity("filament_id", "the filament", "—", ("filaments.csv",)),
    Quantity("length_cm", "filament length (the series: all filaments' total)", "cm",
             ("filaments.csv", FILAMENTS_SERIES)),
    Quantity("cx", "filament centroid, x", "cm", ("filaments.csv",)),
    Quantity("cy", "filament centroid, y", "cm", ("filaments.csv",)),
    Quantity("cz", "filament centroid, z", "cm", ("filaments.csv",)),
)

TIPS_COLUMNS = ("t_ms", "x", "y", "X", "Y", "tip_id")
FILAMENTS_COLUMNS = ("t_ms", "filament_id", "length_cm", "cx", "cy", "cz")
ECG_TIME = "t_ms"

RENAMED = {"u": POTENTIAL}
"""Old output names (before issue 31) and the new ones: ``[output] fields`` refuses them
with a one-line error naming the new name (``u`` now names the displacement)."""

BY_NAME = {q.name: q for q in QUANTITIES}

OLD_NAMES: dict[str, dict[str, str]] = {
    RECORD: {"t_ms": "t", "cavity_pressure_kPa": "p", "cavity_volume_mL": "V",
             "arterial_pressure_kPa": "p_arterial", "outflow_mL_per_ms": "flow",
             "T_a_max": "Ta_max", "V_max": "u_max"},
    TIPS_SERIES: {"t_ms": "t", "V_max": "u_max"},
    FILAMENTS_SERIES: {"t_ms": "t", "V_max": "u_max"},
    EPICARDIUM: {"deformed_coords_end": "end", "deformed_coords_end_systole": "end_systole"},
    SNAPSHOT: {POTENTIAL: "u"},
}
"""Per output, the names it had before issue 31 (new: old), so that folders and
checkpoints written before still read."""


def read(stored, name: str, file: str):
    """``stored[name]`` (a row, a dict, an npz), or the value under the name ``name`` had in
    ``file`` before it was renamed (:data:`OLD_NAMES`)."""
    old = OLD_NAMES.get(file, {}).get(name)
    if name not in stored and old is not None and old in stored:
        return stored[old]
    return stored[name]


def upgraded(row: dict, file: str) -> dict:
    """``row`` with its old names (:data:`OLD_NAMES` of ``file``) renamed to the new ones."""
    back = {old: new for new, old in OLD_NAMES.get(file, {}).items()}
    return {back.get(k, k): v for k, v in row.items()}


def snapshot_name(t: float) -> str:
    """The PNG frame of V at t (ms) in a run's ``frames/``: ``V_000010.0ms.png``."""
    return f"{POTENTIAL}_{t:08.1f}ms.png"


def names_in(file: str) -> set[str]:
    """The names the table allows in ``file`` (families in angle brackets included)."""
    return {q.name for q in QUANTITIES if file in q.files}


def unknown(file: str, written, states=(), electrodes=(), leads=()) -> list[str]:
    """The names of ``written`` the table does not allow in ``file``, given the run's cell
    states, electrodes and leads (the families); [] when all follow the convention."""
    allowed = names_in(file)
    families = {STATE: states, ELECTRODE: electrodes, LEAD: leads}
    for family, members in families.items():
        if family in allowed:
            allowed |= set(members)
    return sorted(set(written) - allowed)


def rst_table() -> str:
    """The convention as the RST table of ``docs/outputs.rst``."""
    rows = [(f"``{q.name}``", q.meaning, q.unit, ", ".join(q.files)) for q in QUANTITIES]
    head = ("name", "quantity", "unit", "written to")
    widths = [max(len(r[k]) for r in (head, *rows)) for k in range(4)]
    rule = "  ".join("=" * w for w in widths)

    def line(r):
        return "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()

    return "\n".join([rule, line(head), rule, *map(line, rows), rule]) + "\n"


if __name__ == "__main__":
    print(rst_table(), end="")
