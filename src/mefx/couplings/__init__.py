"""The couplings of the one coupled run (:class:`mefx.coupling.Simulation`), each behind one
protocol (:mod:`mefx.couplings.protocol`) and made of parts named for their physics:

- :mod:`mefx.couplings.contraction`: the Land 2017 contraction at the solid's nodes, with
  its stretch rate implicit in the solid's step (the distortions ζ and T_a(λ) as a UFL
  tension);
- :mod:`mefx.couplings.cavities`: cavities against a circulation (one cavity in a
  Windkessel, monolithic or secant; N cavities in the closed loop);
- :mod:`mefx.mesh_pair`: how the EP's mesh and the solid's relate (same, coarsened, nested);
- :mod:`mefx.feedback`: the paper's mechanical feedback on the slab (literal and load-path,
  SAD, SAC).

The ventricle's coupling (:class:`mefx.beat.coupling.VentricleCoupling`) and the
biventricle's (:class:`mefx.beat.biventricle.BiventricleCoupling`) compose them.
"""

from mefx.couplings.protocol import BuiltOutside, Coupling

__all__ = ["BuiltOutside", "Coupling"]
