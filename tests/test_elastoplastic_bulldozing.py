"""Front and side-wall bulldozing in ``elastoplastic`` (issue 15): the berm ahead of the wheel
(and the one its side wall pushes) as an elastic–perfectly-plastic element capped by bekker's
passive resistance R_f(z) (F_b(z) for the side wall) (module docstring of
``contact_laws/elastoplastic.py``, Front bulldozing, Side-wall bulldozing).  The kernel is checked point by point against
the oracle in tests/test_elastoplastic_oracle.py (option "front_bulldozing"); here, against
closed forms and the other law:

* a locked wheel dragged at constant sinkage: the berm's force grows linearly with the travel at
  the stiffness k_f = R_f/(m z) and caps at −R_f, holds when the wheel stops, and unloads and
  builds the other way when it backs off; with R_f and k_f written out from Ishigami's (2007)
  D1, D2 here, and the rest of the wrench the law's without the feature, to round-off;
* G's berm part is the derivative of the berm's force (finite differences, elastic state);
* saturated, the pull it costs is bekker's front bulldozing at the same sinkage (``wong_reece``
  with and without ``front_bulldozing``: an independent implementation of the same R_f);
* the fused step (the packed state of the compiled path) equals the generic path with it on;
* the same for the side wall: the lateral berm against the closed form (F_b by ``quad`` here),
  its G[1, 1] part against finite differences, saturated against bekker's side-wall bulldozing
  at β → 90° (where bekker's mobilisation 1 − exp(−|j_y|/K_y) is complete).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from scipy import integrate

from contact_laws.bekker import wong_reece
from contact_laws.elastoplastic import ElastoplasticLaw
from contact_laws.soil import get_soil

from .conftest import SCENARIOS
from .test_bekker import problem_from_u
from .test_elastoplastic_oracle import ishigami_D

TOL = {
    # worst measured over this module [in brackets; the same compiled and interpreted]
    "berm_rel": 1e-12,       # the berm's force vs the closed form, of R_f or F_b: a sum of
    #                          k steps, and for F_b the kernel's 8-point rule against quad [5.6e-16]
    "rest_abs": 1e-11,       # the wrench with the berm minus the berm's vs without it [N]: the
    #                          same soil and band arithmetic, summed in another order    [3.6e-15]
    "fd_rel": 1e-9,          # G's berm part vs a central difference (q is linear there)  [6.7e-13]
    "bekker_rel": 1e-12,     # saturated berm vs bekker's bulldozing (front: R_f at s = −1;
    #                          side: F_b at β → 90°, its mobilisation complete)         [5.6e-16]
    "fused_rel": 1e-9,       # fused vs generic step (tests/test_step.py's bound)
}
R_W, B_W, Z_W, H = 0.15, 0.1, 0.02, 1e-3     # wheel radius, width, sinkage [m]; step [s]


def _passive(soil, b, z, m, g=9.81):
    """(R_f, k_f): b D1 (c z + D2 γ z²/2) and R_f/(m z) (Ishigami 2007; D1, D2 written out in
    tests/test_elastoplastic_oracle.py's ishigami_D)."""
    D1, D2 = ishigami_D(soil.friction_angle)
    R = b * D1 * (soil.cohesion * z + D2 * soil.density * g * z * z / 2)
    return R, R / (m * z)


def _sidewall(soil, r, z, rear_ratio, m, g=9.81):
    """(F_b, k_l): ∫_{θ_r}^{θ_f} D1 (c h + D2 γ h²/2)(r − h cos θ) dθ by quad, and F_b/(m z)."""
    D1, D2 = ishigami_D(soil.friction_angle)
    cos_f = 1.0 - z / r
    th_f = math.acos(cos_f)

    def f(th):
        d = r * (math.cos(th) - cos_f)
        return D1 * (soil.cohesion * d + D2 * soil.density * g * d * d / 2) * (r - d * math.cos(th))

    F = integrate.quad(f, -rear_ratio * th_f, th_f, epsabs=0.0, epsrel=1e-13)[0]
    return F, F / (m * z)


def _dragged(v_x, v_l=0.0):
    """u_c of a locked wheel (ω = 0) whose centre moves at v_x [m/s] (and sideways at v_l)."""
    return np.array([[v_x, v_l, 0.0, 0.0, 0.0, 0.0]])


def _steps(laws, v_x, n, states, v_l=0.0, which="bull"):
    """n steps of each law at the same velocities; per step (lam_w, G, berm force) of each."""
    u = _dragged(v_x, v_l)
    P = problem_from_u(u, np.array([Z_W]), R_W, B_W, h=H)
    out = []
    for _ in range(n):
        row = []
        for k, law in enumerate(laws):
            o = law.evaluate(P, states[k])
            states[k] = law.advance(P, states[k], u, o.lam_w)
            row.append((o.lam_w[0].copy(), o.G[0].copy(), float(getattr(states[k], which)[0])))
        out.append(row)
    return out


@pytest.mark.interp
@pytest.mark.parametrize("soil_name", ["dry_sand", "azimi_2013"])     # c = 0 and c > 0
def test_berm_builds_with_travel_caps_holds_and_reverses(soil_name):
    soil = get_soil(soil_name)
    m, v = 0.04, 0.05
    on = ElastoplasticLaw(soil=soil, front_bulldozing=True, bulldozing_mobilisation=m)
    off = ElastoplasticLaw(soil=soil)
    R, k_f = _passive(soil, B_W, Z_W, m)
    states = [on.initial_state(1), off.initial_state(1)]
    n_fwd = 2 * math.ceil(m * Z_W / (v * H))                 # twice the travel to mobilise it
    q_expected = []
    q = 0.0
    for _ in range(n_fwd):                                   # forward: −k_f x, then −R_f
        q = max(q - k_f * H * v, -R)
        q_expected.append(q)
    for _ in range(20):                                      # stopped: the berm holds its force
        q_expected.append(q)
    for _ in range(3 * n_fwd):                               # backing off: unload, then +R_f
        q = min(q + k_f * H * v, R)
        q_expected.append(q)
    rows = (_steps([on, off], v, n_fwd, states) + _steps([on, off], 0.0, 20, states)
            + _steps([on, off], -v, 3 * n_fwd, states))
    got = np.array([r[0][2] for r in rows])
    assert np.max(np.abs(got - q_expected)) <= TOL["berm_rel"] * R
    # the path does what it is meant to: it caps at −R_f, holds there, caps at +R_f, and builds
    assert q_expected[n_fwd - 1] == q_expected[n_fwd + 19] == -R and q_expected[-1] == R
    assert got[n_fwd // 4] > -0.75 * R
    _only_the_berm_differs(rows, lambda q: [q, 0.0, 0.0, 0.0, R_W * q, 0.0])


def _only_the_berm_differs(rows, wrench_of):
    """Per step, the wrench with the berm minus the wrench without it is the berm's, wrench_of(q)."""
    for (lam_on, _, q_k), (lam_off, _, _) in rows:
        assert np.max(np.abs(lam_on - lam_off - np.array(wrench_of(q_k)))) <= TOL["rest_abs"]


@pytest.mark.interp
def test_berm_part_of_G_is_its_derivative():
    soil = get_soil("azimi_2013")
    on = ElastoplasticLaw(soil=soil, front_bulldozing=True)
    off = ElastoplasticLaw(soil=soil)
    R, _ = _passive(soil, B_W, Z_W, on.bulldozing_mobilisation)
    u0 = np.array([[0.02, 0.0, 0.0, 0.0, 0.4, 0.0]])          # rolling, slipping a little
    P0 = problem_from_u(u0, np.array([Z_W]), R_W, B_W, h=H)
    st_on = dataclasses.replace(on._init(P0), bull=np.array([-0.5 * R]))   # an elastic berm
    st_off = off._init(P0)

    def berm(u):
        P = problem_from_u(u, np.array([Z_W]), R_W, B_W, h=H)
        return on.evaluate(P, st_on).lam_w[0] - off.evaluate(P, st_off).lam_w[0]

    G_berm = on.evaluate(P0, st_on).G[0] - off.evaluate(P0, st_off).G[0]
    assert G_berm[0, 0] < 0.0                                 # the berm is there, and resists
    for col in (0, 4):
        e = 1e-4
        du = np.zeros((1, 6))
        du[0, col] = e
        fd = (berm(u0 + du) - berm(u0 - du)) / (2 * e)
        for row in (0, 4):
            assert abs(fd[row] - G_berm[row, col]) <= TOL["fd_rel"] * abs(G_berm[0, 0]) + 1e-12
    assert np.allclose(G_berm, G_berm.T, rtol=0, atol=1e-12 * abs(G_berm[0, 0]))   # symmetric


@pytest.mark.parametrize("soil_name", ["dry_sand", "azimi_2013"])
def test_saturated_berm_costs_bekkers_front_bulldozing(soil_name):
    soil = get_soil(soil_name)
    on = ElastoplasticLaw(soil=soil, front_bulldozing=True)
    off = ElastoplasticLaw(soil=soil)
    states = [on.initial_state(1), off.initial_state(1)]
    (lam_on, _, _), (lam_off, _, _) = _steps([on, off], 0.05, 100, states)[-1]
    cost = lam_on[0] - lam_off[0]
    bk = [float(wong_reece(Z_W, -1.0, R_W, B_W, soil, front_bulldozing=fb)["F_t"][0])
          for fb in (True, False)]
    assert cost < 0.0
    assert abs(cost - (bk[0] - bk[1])) <= TOL["bekker_rel"] * abs(cost)


def _fused_equals_generic(scenario, overrides):
    """The scenario with elastoplastic run by the fused step and by the generic path (the same
    simulator with its Python glue): their traces agree within TOL["fused_rel"]."""
    from rover_sim.run import Run, TraceRecorder, run
    from rover_sim.scenario import build, load_scenario

    scn = load_scenario(SCENARIOS / scenario, overrides, law="elastoplastic")
    fused, generic = build(scn), build(scn)
    assert fused.sim.fused
    object.__setattr__(generic.sim, "_fused", None)
    traces = []
    for rr in (fused, generic):
        rec = TraceRecorder()
        run(Run(rr.sim, rr.q0, rr.v0, 400, 10), [rec])
        traces.append(rec.result())
    a, b = traces
    for key in ("q", "v", "wheel_force"):
        scale = max(float(np.max(np.abs(b[key]))), 1e-9)
        assert np.max(np.abs(a[key] - b[key])) <= TOL["fused_rel"] * scale, key
    return fused.sim.law, b


def test_fused_step_equals_the_generic_path_with_front_bulldozing():
    law, _ = _fused_equals_generic("rocker_bogie_flat_sand.toml",
                                   ["contact.params.front_bulldozing=true"])
    assert law.front_bulldozing


@pytest.mark.interp
@pytest.mark.parametrize("kw, field", [({"front_bulldozing": 1}, "front_bulldozing"),
                                       ({"bulldozing": "yes"}, "bulldozing"),
                                       ({"bulldozing_mobilisation": 0.0}, "bulldozing_mobilisation"),
                                       ({"bulldozing_mobilisation": 1.5}, "bulldozing_mobilisation")])
def test_bad_bulldozing_parameters_name_the_field(kw, field):
    from contact_laws.base import ParameterError

    with pytest.raises(ParameterError, match=field):
        ElastoplasticLaw(soil=get_soil("dry_sand"), **kw)


@pytest.mark.interp
@pytest.mark.parametrize("soil_name, rear", [("dry_sand", 0.0), ("azimi_2013", 0.3)])
def test_side_berm_builds_with_lateral_travel_caps_holds_and_reverses(soil_name, rear):
    soil = get_soil(soil_name)
    m, v = 0.04, 0.05
    on = ElastoplasticLaw(soil=soil, bulldozing=True, bulldozing_mobilisation=m, rear_ratio=rear)
    off = ElastoplasticLaw(soil=soil, rear_ratio=rear)
    F, k_l = _sidewall(soil, R_W, Z_W, rear, m)
    states = [on.initial_state(1), off.initial_state(1)]
    n = 2 * math.ceil(m * Z_W / (v * H))
    q, q_expected = 0.0, []
    for _ in range(n):                                       # sliding +l: the berm pushes −l
        q = max(q - k_l * H * v, -F)
        q_expected.append(q)
    q_expected += [q] * 20                                   # stopped sideways: it holds
    for _ in range(3 * n):                                   # sliding back
        q = min(q + k_l * H * v, F)
        q_expected.append(q)
    rows = (_steps([on, off], 0.0, n, states, v, "bull_l") + _steps([on, off], 0.0, 20, states, 0.0,
            "bull_l") + _steps([on, off], 0.0, 3 * n, states, -v, "bull_l"))
    got = np.array([r[0][2] for r in rows])
    assert q_expected[n - 1] == q_expected[n + 19] == -F and q_expected[-1] == F
    assert np.max(np.abs(got - q_expected)) <= TOL["berm_rel"] * F
    _only_the_berm_differs(rows, lambda q: [0.0, q, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.interp
def test_side_berm_part_of_G_is_its_derivative():
    soil = get_soil("azimi_2013")
    on = ElastoplasticLaw(soil=soil, bulldozing=True)
    off = ElastoplasticLaw(soil=soil)
    F, _ = _sidewall(soil, R_W, Z_W, 0.0, on.bulldozing_mobilisation)
    u0 = np.array([[0.02, 0.01, 0.0, 0.0, 0.4, 0.0]])
    P0 = problem_from_u(u0, np.array([Z_W]), R_W, B_W, h=H)
    st_on = dataclasses.replace(on._init(P0), bull_l=np.array([0.3 * F]))
    st_off = off._init(P0)

    def berm(u):
        P = problem_from_u(u, np.array([Z_W]), R_W, B_W, h=H)
        return on.evaluate(P, st_on).lam_w[0] - off.evaluate(P, st_off).lam_w[0]

    G_berm = on.evaluate(P0, st_on).G[0] - off.evaluate(P0, st_off).G[0]
    assert G_berm[1, 1] < 0.0 and np.count_nonzero(G_berm) == 1
    e = 1e-4
    du = np.zeros((1, 6))
    du[0, 1] = e
    fd = (berm(u0 + du) - berm(u0 - du)) / (2 * e)
    assert abs(fd[1] - G_berm[1, 1]) <= TOL["fd_rel"] * abs(G_berm[1, 1])


@pytest.mark.parametrize("rear", [0.0, 0.3])
def test_saturated_side_berm_is_bekkers_sidewall_bulldozing(rear):
    soil = get_soil("azimi_2013")
    on = ElastoplasticLaw(soil=soil, bulldozing=True, rear_ratio=rear)
    states = [on.initial_state(1)]
    (lam, _, q), = _steps([on], 0.0, 100, states, 0.05, "bull_l")[-1]
    beta = math.pi / 2 - 1e-9           # sliding sideways: bekker's mobilisation is complete
    bk = [float(wong_reece(Z_W, 0.0, R_W, B_W, soil, beta=beta, bulldozing=True,
                           rear_ratio=rear)["F_l"][0]),
          float(wong_reece(Z_W, 0.0, R_W, B_W, soil, beta=beta, rear_ratio=rear)["F_l"][0])]
    assert q < 0.0
    assert abs(q - (bk[0] - bk[1])) <= TOL["bekker_rel"] * abs(q)


def test_fused_step_equals_the_generic_path_with_side_wall_bulldozing():
    law, b = _fused_equals_generic("four_wheel_skid_turn.toml", ["contact.params.bulldozing=true",
                                                                 "contact.params.front_bulldozing=true"])
    assert law.bulldozing and np.abs(b["wheel_force"][..., 1]).max() > 1.0   # sliding sideways
