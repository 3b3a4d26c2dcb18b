"""The experiments of ``mefx reproduce`` by name, and the groups the report shows them in.

It imports nothing and lives outside :mod:`mefx.experiments`, so that the dependency runs
one way: the experiments write the report (:mod:`mefx.report`), the report reads their
results.json and this list, never the experiments themselves.
"""

ORDER = ("baseline-cv", "cv-sweep", "s1s2", "point", "corners", "spiral-drift", "chirality",
         "ambiguities", "calibration")
"""The paper's experiments, in the order ``all`` runs them."""

PAPER_TITLE = "reproduction of Loppini et al. (2018)"

GROUPS = (("community benchmarks", ("niederer", "land"),
           "The benchmark's definition and the published results: the documentation, "
           "benchmarks page."),
          ("a beating left ventricle", ("lv-beat",),
           "The beat's model, its sizes and what it measures: the documentation, ventricle "
           "page."),
          ("a beating biventricle", ("biv-beat",),
           "Both ventricles in a closed loop, its sizes and what it measures: the "
           "documentation, ventricle page (the biventricle)."),
          ("commotio cordis", ("commotio",),
           "The impact, the SAC, the outcome rule and the sizes: the documentation, "
           "commotio page."))
"""Beside the paper: (the report's name for the group, its experiments, where a reader finds
their definition), each reproduced by name only (not part of ``all``, which is the paper)."""

BENCHMARKS = tuple(n for _, names, _ in GROUPS for n in names)
"""Every experiment outside the paper."""

NAMES = (*ORDER, *BENCHMARKS, "all")

MODULES = {"baseline-cv": "baseline_cv", "cv-sweep": "cv_sweep", "s1s2": "s1s2",
           "point": "point", "corners": "corners", "spiral-drift": "spiral_drift",
           "chirality": "chirality", "ambiguities": "ambiguities", "calibration": "calibration",
           "niederer": "niederer", "land": "land", "lv-beat": "lv_beat",
           "biv-beat": "biv_beat", "commotio": "commotio"}
"""Name → its module in :mod:`mefx.experiments`."""
