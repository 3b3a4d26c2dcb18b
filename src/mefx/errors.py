"""The errors a user of mefx catches, each defined once here.

The modules that raise them import them from here, so both spellings name one class::

    from mefx.scenario import ScenarioError       # as before
    from mefx.errors import ScenarioError          # the same class object

Each ``...Error`` of bad input is a :class:`ValueError` whose message is one line naming
the field, file or region; the failures of a run (:class:`SolidDiverged`,
:class:`IndefiniteDiffusion`, :class:`RunStopped`, :class:`CannotResume`) are
:class:`RuntimeError` s. This module imports only the standard library: catching an
error needs no dolfinx.
"""

from __future__ import annotations

import traceback
from typing import TYPE_CHECKING

if TYPE_CHECKING:                                   # pragma: no cover
    from mefx.diffusion import Definiteness

__all__ = ["ScenarioError", "GeometryError", "CirculationError", "CellModelError", "UnitError",
           "ProtocolError", "RunFolderError", "CannotResume", "SolidDiverged",
           "IndefiniteDiffusion", "RunStopped"]


# ---------------------------------------------------------------- bad input (ValueError)

class ScenarioError(ValueError):
    """A scenario that cannot be run; ``str()`` is one line per problem, naming the field."""


class GeometryError(ValueError):
    """A geometry that cannot be built or a region it does not have; one line that says
    which file, tag or name."""


class CirculationError(ValueError):
    """Circulation parameters that cannot describe a circulation, or a step that cannot be
    taken: one line naming the field, or the phase and time."""


class CellModelError(ValueError):
    """A model file that cannot be used: the message names the file and what is wrong."""


class UnitError(ValueError):
    """A tissue quantity that cannot be read as one of its kind (no unit, an unknown or
    wrong-dimension unit, a value not > 0): one line saying what it should be."""


class ProtocolError(ValueError):
    """A protocol or cable that cannot be run; ``field`` names the offending input (a
    dataclass field, which the command line maps to its option)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field, self.message = field, message


class RunFolderError(ValueError):
    """An output folder a run may not write into as asked (one line, naming it)."""


# ---------------------------------------------------------------- failed runs (RuntimeError)

class CannotResume(RuntimeError):
    """A run that cannot continue from its folder's checkpoint (none complete, written by an
    older mefx, or by a different scenario): one line saying which and why."""


class SolidDiverged(RuntimeError):
    """Newton did not converge; the message says at which load and with which residuals."""


class IndefiniteDiffusion(RuntimeError):
    """A diffusion tensor that is not positive definite somewhere: ``result`` (a
    :class:`mefx.diffusion.Definiteness`) says its smallest eigenvalue, where and over
    which fraction of the domain; ``t`` the time (ms) or None."""

    def __init__(self, result: Definiteness, t: float | None = None, what: str = "D"):
        self.result, self.t = result, t
        super().__init__(result.describe(what) + (f" at t = {t:g} ms" if t is not None else ""))


class RunStopped(RuntimeError):
    """A run that cannot go on; ``kind`` names why, ``where`` is a reference point or None."""

    def __init__(self, kind: str, message: str, t: float, where=None):
        super().__init__(message)
        self.kind, self.t, self.where = kind, t, where

    def __reduce__(self):                     # crosses ranks (allgather) whole
        return (type(self), (self.kind, str(self), self.t, self.where), self.__dict__)

    @classmethod
    def from_exception(cls, e: Exception, t: float, during: str) -> "RunStopped":
        """An unexpected exception as a stop of kind ``error``, its traceback kept."""
        stop = cls("error", f"{type(e).__name__} in {during}: {e}", t)
        stop.traceback = traceback.format_exc()
        return stop

    def as_dict(self) -> dict:
        out = {"kind": self.kind, "t_ms": self.t, "message": str(self),
               "where_cm": None if self.where is None else list(map(float, self.where))}
        if getattr(self, "traceback", None):
            out["traceback"] = self.traceback
        return out
