"""The report of a folder that holds what a new user runs first, ``mefx reproduce lv-beat
--quick``: it shows every number its results.json holds (activation time and APD90 per
feedback, their per-node differences from the run without feedback, SAD − none on the
epicardium, with a figure), says what is not measured and why, lists every experiment not
run with the command that runs it, and gives sizes in kB / MB.

The results are those of real runs (tests/data: ``reproduce lv-beat`` at ``--quick``, 400
ms, and at the test size, 60 ms, which repolarises nothing); the numbers in the tables are
checked against other keys of the same results (``map_differences``, ``runs[].maps``),
not against the rows the tables are made from."""

import json
import re
from pathlib import Path

from mefx import report
from mefx.io import figures
from mefx.io.sizes import size_text, tree_bytes
from mefx.registry import BENCHMARKS, ORDER

DATA = Path(__file__).parent / "data"
FEEDBACKS = ["none", "geometric", "sad", "sac", "sad+sac"]


def folder(tmp_path, which: str = "quick", quick: bool = True) -> tuple[Path, dict]:
    res = json.loads((DATA / f"lv_beat_{which}_results.json").read_text())
    res["quick"] = quick
    (tmp_path / "lv-beat").mkdir(parents=True)
    (tmp_path / "lv-beat" / "results.json").write_text(json.dumps(res))
    return tmp_path, res


def table_after(md: str, heading: str) -> dict[str, dict[str, str]]:
    """The Markdown table following the line starting with ``heading``: quantity →
    {column: cell}."""
    lines = md.split(heading, 1)[1].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split(" | ")])
    header, body = rows[0], rows[2:]
    return {r[0]: dict(zip(header, r)) for r in body}


def close(cell: str, value: float) -> bool:
    """The table's cell is ``value`` rounded to the digits it shows."""
    digits = len(cell.split(".")[1]) if "." in cell else 0
    return abs(float(cell) - value) <= 0.5 * 10.0 ** -digits + 1e-12


def test_a_beat_folder_is_reported_with_its_activation_and_apd_per_feedback(tmp_path):
    out, res = folder(tmp_path)
    md = report.render(out)
    assert "No experiment of the paper has been run here" not in md
    ep = table_after(md, "Activation and APD per feedback")
    assert list(next(iter(ep.values())))[2:] == FEEDBACKS
    runs = {r["feedback"]: r["maps"] for r in res["runs"]}
    for fb in FEEDBACKS:
        for what, key, stat in (("activation time, mean", "activation", "mean_ms"),
                                ("activation time, max", "activation", "max_ms"),
                                ("APD90, mean", "apd90", "mean_ms"), ("APD90, max", "apd90", "max_ms")):
            assert close(ep[what][fb], runs[fb][key][stat]), (what, fb)
    diffs = res["map_differences"]
    for fb in FEEDBACKS[1:]:
        d = diffs[fb.replace("+", "-")]
        for what, key in (("activation", "activation"), ("apd90", "apd90")):
            assert close(ep[f"{what} − none, mean over nodes"][fb], d[key]["mean_ms"])
            assert close(ep[f"{what} − none, max abs over nodes"][fb], d[key]["max_abs_ms"])
        assert ep["activation − none, mean over nodes"]["none"] == "—"
    epi = res["activation_sad_minus_none"]["epicardium"]
    assert f"on the epicardium: mean {report._num(epi['mean_ms'])} ms" in md
    # the differences' figure, drawn by the report beside the results
    assert "(lv-beat/differences_from_none.png)" in md
    assert (out / "lv-beat" / "differences_from_none.png").stat().st_size > 10_000
    # no APD is missing here; the CV is not the beat's, and the report says whose it is
    missing = md.split("Not measured here:", 1)[1].split("\n\n")[1]
    assert "APD90" not in missing and "conduction velocity" in missing and "`baseline-cv`" in missing


def test_what_is_not_run_is_named_with_its_command(tmp_path):
    out, _ = folder(tmp_path)
    md = report.render(out)
    held = table_after(md, "## What this folder holds")
    assert list(held) == ["`lv-beat`"] and held["`lv-beat`"]["mode"] == "quick"
    missing = table_after(md, "Not run here")
    assert list(missing) == [f"`{n}`" for n in (*ORDER, *BENCHMARKS) if n != "lv-beat"]
    for n in missing:
        assert missing[n]["command"] == f"`mefx reproduce {n.strip('`')} --out {out} --quick`"
    assert f"`mefx reproduce all --out {out} --quick`" in md
    # full-size results: the commands are the full ones
    full, _ = folder(tmp_path / "full", quick=False)
    md = report.render(full)
    assert "--quick" not in md and f"`mefx reproduce s1s2 --out {full}`" in md
    assert "**Quick mode**" not in md


def test_an_unrepolarised_beat_says_apd90_was_not_measured_and_why(tmp_path):
    out, res = folder(tmp_path, "tiny")
    md = report.render(out)
    ep = table_after(md, "Activation and APD per feedback")
    assert all(ep["APD90, mean"][fb] == "not measured" for fb in FEEDBACKS)
    assert "apd90 − none, mean over nodes" not in ep           # never computed: no row
    end = res["options"]["sizes"]["duration"]
    assert (f"- APD90: in {', '.join(FEEDBACKS)}: no node repolarised to 90 % within the "
            f"run's {end:g} ms") in md


def test_sizes_read_in_kb_and_mb(tmp_path):
    assert [size_text(n) for n in (0, 512, 999, 1_000, 89_400, 99_499, 100_000, 3_249_000,
                                   2_500_000_000)] == \
        ["0 B", "512 B", "999 B", "1 kB", "89 kB", "99 kB", "0.1 MB", "3.2 MB", "2.5 GB"]
    out, _ = folder(tmp_path)
    runs = out / "lv-beat" / "runs" / "none"
    runs.mkdir(parents=True)
    (runs / "beat.bp").write_bytes(b"\0" * 1_234_567)
    (out / "lv-beat" / "pv_loops.png").write_bytes(b"\0" * 45_000)
    md = report.render(out)
    total = sum(p.stat().st_size for p in (out / "lv-beat").rglob("*") if p.is_file())
    assert tree_bytes(out / "lv-beat") == total
    assert f"Its folder `lv-beat/`: {size_text(total)} (runs/ 1.2 MB, pv_loops.png 45 kB" in md
    assert re.search(r"\b\d{4,} (B|bytes)\b", md) is None
    # a figure the results name but the folder lacks is said to be missing, not linked
    assert "its file `lv-beat/pressure_volume_time.png` is not in this folder" in md
    assert "(lv-beat/pv_loops.png)" in md and "(lv-beat/pressure_volume_time.png)" not in md


def test_a_folder_of_one_run_is_named_for_what_it_is(tmp_path):
    (tmp_path / "summary.json").write_text("{}")
    md = report.render(tmp_path)
    assert "Nothing has been run yet." in md and "a single run of `mefx run`" in md
    assert f"`mefx reproduce all --out {tmp_path}`" in md


def test_the_differences_figure_is_symmetric_about_zero_and_holds_every_node():
    cases = ["geometric", "sad", "sac"]
    act = [(-0.9, 8.6), (-0.92, 8.61), None]
    apd = [(-0.08, 5.2), (0.03, 0.4), (0.1, 5.5)]
    fig = figures.differences_by_case(Path("/dev/null"), cases, {"activation (ms)": act,
                                                                  "APD90 (ms)": apd}, "t")
    plots = [ax for ax in fig.axes if ax.get_ylabel()]
    for ax, values in zip(plots, (act, apd)):
        lo, hi = ax.get_ylim()
        assert lo == -hi and hi >= max(v[1] for v in values if v)
        heights = [p.get_height() for p in ax.patches]
        assert heights == [v[0] for v in values if v]
    assert any(t.get_text() == "not\nmeasured" for t in plots[0].texts)
