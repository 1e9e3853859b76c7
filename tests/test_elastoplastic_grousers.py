"""Grousers in ``elastoplastic`` (issue 15): the same terms as ``bekker`` (shear band at the tip
circle r + h_g, Rankine passive thrust per grouser in the band's strength).  The kernel is
checked against the oracle in tests/test_elastoplastic_oracle.py (option "grousers"); here the
physics: a driven wheel at low slip pushes harder with grousers, h_g = 0 or no grousers is the
smooth wheel bit for bit, and the steady band matches bekker's grouser thrust direction."""
from __future__ import annotations

import numpy as np
import pytest

from contact_laws.elastoplastic import ElastoplasticLaw
from contact_laws.soil import get_soil

from .test_bekker import problem_from_u, rolling_u

TOL = {"steps": 1500, "h": 1e-3,
       # elastoplastic's steady band vs bekker's Janosi–Hanamoto shear: the grouser gain in F_t
       # at s = 0.1, z = 2 cm (measured: 5.95 N vs 6.44 N, 8 % apart)
       "gain_vs_bekker_rel": 0.2}


def _steady_pull(law, s=0.1, r=0.15, b=0.1, z=0.02, v=0.1):
    """A wheel held at sinkage z rolling at v with slip s until its band has turned past the
    contact arc (1.5 s): the mean F_t and torque of the last 0.2 s."""
    u = rolling_u(np.array([v]), [s], r)
    st = law.initial_state(1)
    F, T = [], []
    for k in range(TOL["steps"]):
        p = problem_from_u(u, np.array([z]), r, b, h=TOL["h"])
        out = law.evaluate(p, st)
        st = law.advance(p, st, u, out.lam_w)
        if k >= TOL["steps"] - 200:
            F.append(out.lam_w[0, 0])
            T.append(r * out.lam_w[0, 0] - out.lam_w[0, 4])
    return float(np.mean(F)), float(np.mean(T))


@pytest.mark.slow
def test_grousers_push_harder_at_low_slip():
    soil = get_soil("dry_sand")
    smooth = _steady_pull(ElastoplasticLaw(soil=soil))
    lug = _steady_pull(ElastoplasticLaw(soil=soil, grouser_height=0.01, grouser_count=24))
    assert lug[0] > smooth[0] and lug[1] > smooth[1], (smooth, lug)
    from contact_laws.bekker import wong_reece
    wr = [float(wong_reece(0.02, 0.1, 0.15, 0.1, soil, **kw)["F_t"][0])
          for kw in ({}, {"grouser_height": 0.01, "grouser_count": 24})]
    gain, gain_wr = lug[0] - smooth[0], wr[1] - wr[0]
    assert abs(gain - gain_wr) <= TOL["gain_vs_bekker_rel"] * gain_wr, (gain, gain_wr)


def test_zero_grousers_are_the_smooth_wheel():
    soil = get_soil("dry_sand")
    u = rolling_u(np.array([0.1, 0.1]), [0.2, -0.3], 0.15)
    p = problem_from_u(u, np.array([0.02, 0.03]), 0.15, 0.1, h=1e-3)
    base = ElastoplasticLaw(soil=soil)
    for kw in ({"grouser_height": 0.0, "grouser_count": 24}, {"grouser_height": 0.01}):
        law = ElastoplasticLaw(soil=soil, **kw)
        a, b_ = base.evaluate(p, base.initial_state(2)), law.evaluate(p, law.initial_state(2))
        assert np.array_equal(a.lam_w, b_.lam_w) and np.array_equal(a.G, b_.G)
