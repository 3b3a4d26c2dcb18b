"""How big a demo runs: ``MEFX_DEMO_SIZE`` = ``test`` (the test suite: seconds),
``docs`` (the documentation build, the default) or ``full``."""

import os

SIZES = ("test", "docs", "full")


def size() -> str:
    s = os.environ.get("MEFX_DEMO_SIZE", "docs")
    if s not in SIZES:
        raise SystemExit(f"MEFX_DEMO_SIZE must be one of {SIZES}, got {s!r}")
    return s


def pick(test, docs, full=None):
    """The value for this size."""
    return {"test": test, "docs": docs, "full": docs if full is None else full}[size()]
