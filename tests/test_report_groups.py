"""The report from a folder of results: each group beside the paper under its own heading
(the beating ventricle is not a community benchmark), and a report module that imports no
experiment (the experiments write the report, not the other way round)."""

import json
import re
import subprocess
import sys
from pathlib import Path

from mefx import report


def _results(out: Path, name: str, title: str) -> None:
    res = {"experiment": name, "title": title, "spec_item": "", "rows": [], "claims": [],
           "figures": [], "notes": [f"a note of {name}"], "tables": [], "options": {},
           "quick": True, "wall_s": 1.0, "case_wall_s": 1.0,
           "finished": "2026-01-01T00:00:00+00:00"}
    (out / name).mkdir(parents=True)
    (out / name / "results.json").write_text(json.dumps(res))


def test_the_beating_ventricle_has_its_own_group_in_the_markdown_and_the_html(tmp_path):
    _results(tmp_path, "niederer", "Niederer et al. 2011 EP benchmark")
    _results(tmp_path, "lv-beat", "A beating left ventricle with mechano-electric feedback")
    md = report.write(tmp_path).read_text()
    page = (tmp_path / "report.html").read_text()
    headings = [line for line in md.splitlines() if line.startswith("#")]
    assert headings == ["# mefx: community benchmarks and a beating left ventricle",
                        "## What this folder holds",
                        "## Community benchmarks",
                        "### Niederer et al. 2011 EP benchmark (`niederer`)",
                        "## A beating left ventricle",
                        "### A beating left ventricle with mechano-electric feedback (`lv-beat`)"]
    beat = md.split("## A beating left ventricle\n")[1]
    assert "a note of lv-beat" in beat and "a note of niederer" not in beat
    assert "ventricle page" in beat and "benchmarks page" not in beat
    h2 = re.findall(r"<h2>(.*?)</h2>", page)
    assert h2 == ["What this folder holds", "Community benchmarks", "A beating left ventricle"], h2


def test_a_report_of_the_ventricle_alone_is_titled_for_it(tmp_path):
    _results(tmp_path, "lv-beat", "A beating left ventricle with mechano-electric feedback")
    md = report.render(tmp_path)
    assert md.splitlines()[0] == "# mefx: a beating left ventricle"
    assert "Community benchmarks" not in md and "benchmark" not in md.splitlines()[0]


def test_the_report_imports_no_experiment():
    code = "import sys, mefx.report; print(sorted(m for m in sys.modules if 'experiments' in m))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
