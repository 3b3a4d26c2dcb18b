"""One name per quantity in every output (issue 31): the convention, held here once.

Every writer — ``fields.bp`` (and ``fields-<k>ms.bp``), the beat's ``beat.bp``, ``final.npz``,
``activation.npz``, ``maps.npz``/``maps.bp``, ``state.npz``/``state.bp`` of ``mefx static``,
the CSVs — names what it writes from :data:`QUANTITIES`, and the table in
``docs/outputs.rst`` is :func:`rst_table` (a test checks it is current; ``python -m
mefx.io.names`` prints it). Names in angle brackets stand for a family: the cell model's
own state names, the electrodes the scenario names and the leads made from them.

The potential is ``V`` whatever the cell model calls it in its equations (Fenton–Karma's
``u``): nondimensional (rest 0, peak about 1) for Fenton–Karma and the other
nondimensional models, mV for ten Tusscher–Panfilov and models in mV. ``u`` is the
displacement. Internal checkpoint keys keep their old names (``u`` for the potential), so
older checkpoints resume.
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

_RUN = ("fields.bp", "final.npz")
_BEAT = ("beat.bp",)

QUANTITIES: tuple[Quantity, ...] = (
    Quantity(POTENTIAL, "transmembrane potential", "1 (Fenton–Karma) or mV (TP06)",
             (*_RUN, *_BEAT)),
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
             ("activation.npz", "maps.npz", "maps.bp")),
    Quantity("repolarisation_ms", "90 % repolarisation time", "ms", ("maps.npz", "maps.bp")),
    Quantity("apd90_ms", "APD90", "ms", ("maps.npz", "maps.bp")),
    Quantity("apd_ms", "APD at the fixed threshold", "ms", ("maps.npz", "maps.bp")),
    Quantity("coords", "node positions X on the reference mesh", "cm",
             ("final.npz", "activation.npz", "maps.npz", "state.npz")),
    Quantity("deformed_coords", "node positions x = X + u (None without mechanics)", "cm",
             ("final.npz", "activation.npz")),
    Quantity("cells", "the mesh's cells as node indices", "—",
             ("activation.npz", "maps.npz", "state.npz")),
    Quantity("t_ms", "time", "ms", ("final.npz", "ecg.csv", "tips.csv", "filaments.csv")),
    Quantity(ELECTRODE, "pseudo-ECG at a named electrode", "the potential's", ("ecg.csv",)),
    Quantity(LEAD, "a lead: lead I, II, III, aVR, aVL, aVF (and V1–V6 − W)", "the potential's",
             ("ecg.csv",)),
    Quantity("x", "tip position (deformed), x", "cm", ("tips.csv",)),
    Quantity("y", "tip position (deformed), y", "cm", ("tips.csv",)),
    Quantity("X", "tip position (reference), X", "cm", ("tips.csv",)),
    Quantity("Y", "tip position (reference), Y", "cm", ("tips.csv",)),
    Quantity("tip_id", "the tip's trajectory", "—", ("tips.csv",)),
    Quantity("filament_id", "the filament", "—", ("filaments.csv",)),
    Quantity("length_cm", "filament length", "cm", ("filaments.csv",)),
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
