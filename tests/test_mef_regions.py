"""The MEF loop on a 3D box loaded by boundary conditions on its named regions (issue 22),
against closed forms: symmetry planes x0, y0, z0 held in their normal direction and x1
displaced by 0.2 cm give the homogeneous incompressible stretch F = diag(λ, λ^-½, λ^-½),
λ = 1.2, so an oblique fibre f0 = (e1 + e2)/√2 stretches by λ_f = √((λ² + 1/λ)/2) at every
node, and unstimulated tissue relaxes to the resting potential of the SAC balance at λ_f.
Newton to 1e-11: at the default 1e-6 the homogeneous state is off by 2e-9."""

import numpy as np
import pytest
from scipy.optimize import brentq

from mefx.coupling import ElectroSetup, Simulation
from mefx.feedback import MechanicsSetup
from mefx.geometry import Block
from mefx.ionic import FentonKarma
from mefx.mef import StretchActivatedCurrent
from mefx.solid import Displacement, Fixed, SolverPolicy

LAM = 1.2
LAM_F = np.sqrt((LAM ** 2 + 1 / LAM) / 2)
BCS = (Fixed("x0", (0,)), Fixed("y0", (1,)), Fixed("z0", (2,)),
       Displacement("x1", (LAM - 1, None, None)))


def sac_rest(gs: float, lam: float, m: FentonKarma = FentonKarma()) -> float:
    """At rest u < u_c, v = w = 1: 0 = −I_so − I_si + I_sac, i.e.
    u/τ_o − (1 + tanh(k (u − u_c^si)))/(2 τ_si) = G_s (λ − 1)(u_sac − u), u_sac = 0.4."""
    def balance(u):
        i_ion = u / m.tau_o - (1 + np.tanh(m.k * (u - m.u_c_si))) / (2 * m.tau_si)
        return -i_ion + gs * max(lam - 1, 0.0) * (0.4 - u)
    return brentq(balance, 0.0, m.u_c, xtol=1e-15)


@pytest.mark.parametrize("scheme", ["load-path", "literal"])
def test_the_sac_on_an_oblique_fibre_of_a_box_settles_at_its_closed_form_rest(scheme):
    gs = 0.125
    ms = MechanicsSetup(bcs=BCS, sac=StretchActivatedCurrent(gs), scheme=scheme,
                        fibre=(1.0, 1.0, 0.0), newton=SolverPolicy(rtol=1e-11))
    with Simulation(ElectroSetup(geometry=Block(1.0, 1.0, 1.0, 2, 2, 2), mechanics=ms)) as sim:
        np.testing.assert_allclose(sim.lam.x.array, LAM_F, rtol=0, atol=1e-9)
        sim.feedback.prepare_output()          # load-path: the step's state into the solid
        x = sim.feedback.mech.deformed(np.array([[1.0, 1.0, 1.0], [0.5, 0.5, 0.25]]))
        np.testing.assert_allclose(x, [[LAM, LAM ** -0.5, LAM ** -0.5],
                                       [0.5 * LAM, 0.5 * LAM ** -0.5, 0.25 * LAM ** -0.5]],
                                   atol=1e-9)
        t_end = 250.0 if scheme == "load-path" else 20.0       # literal: a solve every step
        summary = sim.run(t_end)
        assert sim.stopped is None and summary["mechanics"]["scheme"] == scheme
        np.testing.assert_allclose(sim.lam.x.array, LAM_F, rtol=0, atol=1e-9)
        u = sim.u.x.array
        if scheme == "load-path":
            np.testing.assert_allclose(u, sac_rest(gs, LAM_F), rtol=0, atol=1e-10)
        else:                       # on its way there: above rest, rising towards the balance
            assert 0 < u.min() and u.max() < sac_rest(gs, LAM_F)
