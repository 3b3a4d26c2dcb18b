"""What every section of a scenario shares: the pydantic base (unknown keys refused,
immutable, attribute docstrings) and the bounded floats, those of the observers' own
sections (:mod:`mefx.analysis.registry`)."""

from mefx.analysis.registry import NonNegFloat, PositiveFloat
from mefx.analysis.registry import Section as _Section

__all__ = ["NonNegFloat", "PositiveFloat", "_Section"]
