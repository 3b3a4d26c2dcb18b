"""The built-in optional observers, one module each (see :mod:`mefx.analysis.registry`):
its keys of ``[analysis]``, how it is built from a scenario and the files it writes. A
module dropped here is found by :func:`mefx.analysis.registry.specs`; like the
configuration, these modules import no dolfinx (the observer classes are imported by
``build``)."""
