"""Issue 8: the compiled step (rover_sim._kernels) against the NumPy step it replaces.

Every step below starts the two paths from the same (q, v, t, law state) taken from a NumPy run,
so the comparison is of one step's arithmetic, not of two trajectories that drift apart.  The
NumPy path is itself checked against closed forms and Pinocchio in test_dynamics.py; the kernels'
factorisations are checked against NumPy's here too.
"""
from __future__ import annotations

import numpy as np
import pytest

from contact_laws import _jit, available_laws
from rover_sim import _kernels as K
from rover_sim.scenario import build, load_scenario

from .conftest import SCENARIOS

TOL = {
    "factor_rel": 1e-12,     # Cholesky / LU solves against numpy.linalg.solve
    "dv_abs": 1e-9,          # m/s, rad/s: Δv of one step, compiled vs NumPy
    "lam_rel": 1e-7,         # applied wheel wrench, relative to the largest component
    # ideal rolling: 4–6 wheels on one rigid chassis are redundant rows; the regularisation
    # ε = 1e-10 (relative) makes their split unique but amplifies round-off by up to 1/ε
    "lam_rel_redundant": 1e-4,
    "mu_rel": 1e-7,          # joint-row multipliers, relative to the largest
    "force_floor": 1e-6,     # N, N·m: the scale below which a difference is absolute
    "force_floor_redundant": 1e-4,
}

pytestmark = pytest.mark.skipif(not _jit.ENABLED, reason="Numba not available or ROVER_SIM_JIT=0")

CASES = [
    ("rocker_bogie_flat_sand.toml", 400),
    ("four_wheel_skid_turn.toml", 300),
    ("single_wheel_slip_sweep.toml", 300),
]


def test_factorisations_match_numpy():
    rng = np.random.default_rng(0)
    for n in (1, 5, 20):
        A = rng.normal(size=(n, n))
        S = A @ A.T + n * np.eye(n)
        B = rng.normal(size=(n, 3))
        piv = np.empty(n, dtype=np.int64)
        for mat, symmetric, kind in ((S, True, 1), (A, False, 2)):
            F = mat.copy()
            assert K.factor(F, symmetric, piv) == kind
            X = B.copy()
            K.fsolve(F, kind, piv, X)
            ref = np.linalg.solve(mat, B)
            assert np.max(np.abs(X - ref)) <= TOL["factor_rel"] * np.linalg.cond(mat) * np.max(np.abs(ref))
    assert not K.chol(-np.eye(3))
    assert K.factor(-np.eye(3), True, np.empty(3, dtype=np.int64)) == 2   # not PD: LU
    assert not K.lu(np.zeros((3, 3)), np.empty(3, dtype=np.int64))


def _close(a, b, rel, floor):
    """(largest difference, allowed): relative to the largest |b|, never below ``floor``."""
    if not np.size(b):
        return 0.0, 0.0
    return float(np.max(np.abs(a - b))), max(rel * float(np.max(np.abs(b))), floor)


@pytest.mark.parametrize("law", sorted(available_laws()))   # every registered law, plug-ins too
@pytest.mark.parametrize("scenario,n_steps", CASES)
def test_compiled_step_matches_numpy_step(scenario, n_steps, law):
    # ideal rolling cannot slip: a test bed that prescribes 20 % slip is a contradiction
    overrides = ["testbed.slip=0.0"] if (law == "ideal_rolling" and "single_wheel" in scenario) else []
    scn = load_scenario(SCENARIOS / scenario, overrides, law=law)
    sim, q, v = build(scn)
    state, t = sim.initial_state(), 0.0
    redundant = law == "ideal_rolling"
    lam_rel = TOL["lam_rel_redundant"] if redundant else TOL["lam_rel"]
    floor = TOL["force_floor_redundant"] if redundant else TOL["force_floor"]
    for k in range(n_steps):
        sim.compiled = False
        ref = sim.step(q, v, t, state)
        sim.compiled = True
        res = sim.step(q, v, t, state)
        err = float(np.max(np.abs(res.v - ref.v)))
        assert err <= TOL["dv_abs"], f"step {k}: |Δv| differs by {err:.3g}"
        e, tol = _close(res.lam_applied, ref.lam_applied, lam_rel, floor)
        assert e <= tol, f"step {k}: wheel wrench differs by {e:.3g} N (tol {tol:.3g})"
        e, tol = _close(res.lam_rows, ref.lam_rows, max(TOL["mu_rel"], lam_rel), floor)
        assert e <= tol, f"step {k}: joint-row multipliers differ by {e:.3g} (tol {tol:.3g})"
        assert np.allclose(res.tau, ref.tau, rtol=1e-9, atol=1e-9)
        assert np.allclose(res.q, ref.q, rtol=0.0, atol=1e-12)
        q, v, state, t = ref.q, ref.v, ref.state, t + sim.h


def test_compiled_actuation_matches_python():
    """Every command kind, saturating and not, constant and scheduled, continuous joints included."""
    from contact_laws import make_law
    from rover_sim.integrator import JointCommand, Schedule, Simulator
    from rover_sim.model import load_rover
    from rover_sim.terrain import Flat
    import pinocchio as pin

    model = load_rover(SCENARIOS.parent / "models/urdf/rocker_bogie.urdf")
    ramp = Schedule((0.0, 1.0), (0.0, 2.0))
    cmds = [
        JointCommand("speed", ("left_front_wheel_joint", "left_middle_wheel_joint"), ramp, 200.0, 5.0),
        JointCommand("speed", ("right_front_wheel_joint",), Schedule.constant(1.0), 50.0),
        JointCommand("torque", ("right_middle_wheel_joint", "left_front_wheel_joint"), ramp),
        JointCommand("hold", ("left_rear_steer_joint", "right_rear_steer_joint"), Schedule.constant(0.1)),
        JointCommand("hold", ("left_front_steer_joint",), ramp),
        JointCommand("hold", ("right_rear_wheel_joint",), ramp),          # continuous: wraps
        JointCommand("velocity", ("right_front_steer_joint",), ramp),
    ]
    sim = Simulator(model, Flat(), make_law("visco_elastic"), cmds, h=1e-3, gravity=3.711)
    rng = np.random.default_rng(3)
    for t in (0.0, 0.3, 0.9995, 1.0, 2.0):   # 1.0, 2.0: past the ramp's last knot (cached values)
        q = pin.randomConfiguration(model.pin_model, -np.ones(model.nq), np.ones(model.nq))
        v = rng.normal(scale=3.0, size=model.nv)
        ref = sim._actuation(t, q, v)
        got = sim._actuation_compiled(t, q, v)
        for a, b in zip(got, ref):
            np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("scenario", ["rocker_bogie_flat_sand.toml", "four_wheel_skid_turn.toml",
                                      "single_wheel_slip_sweep.toml"])
def test_compiled_delassus_matches_numpy(scenario):
    """W and u_free of the step (coulomb's inputs), from the Cholesky kernel and from NumPy."""
    from rover_sim.integrator import _CompiledDynamics, _Dynamics

    sim, q, v = build(load_scenario(SCENARIOS / scenario, law="visco_elastic"))
    state, t = sim.initial_state(), 0.0
    for k in range(200):
        res = sim.step(q, v, t, state)
        q, v, state, t = res.q, res.v, res.state, t + sim.h
    M_t, c = sim.data.compute(q, v)
    cs = sim.contact.compute(sim.data, v)
    f, D, A_J, b_J = sim._actuation(t, q, v)
    pd = sim.data.pin_data
    fast = _CompiledDynamics(pd.M, pd.nle, f, D, sim.h, cs.A_w, A_J, b_J, v)
    M_t.flat[::M_t.shape[0] + 1] += sim.h * D
    ref = _Dynamics(sim, M_t, sim.h * (f - c), A_J, b_J, v, cs.A_w)
    W, W_ref = fast.delassus(), ref.delassus()
    # measured ≤ 2.2e-15 relative on the three scenarios (W), ≤ 1.2e-16 (u_free)
    assert np.max(np.abs(W - W_ref)) <= TOL["factor_rel"] * np.max(np.abs(W_ref))
    assert np.array_equal(W, W.T)
    u_ref = ref.u_free()
    assert np.max(np.abs(fast.u_free() - u_ref)) <= TOL["factor_rel"] * np.max(np.abs(u_ref))
    # the force rows alone (what coulomb asks for), against the full operator's sub-block
    W3 = fast.delassus((0, 1, 2))
    assert W3.shape == (3 * sim.nw, 3 * sim.nw)
    assert np.max(np.abs(W3 - ref.delassus((0, 1, 2)))) <= TOL["factor_rel"] * np.max(np.abs(W_ref))
    with pytest.raises(ValueError, match="rows"):
        fast.delassus((0, 6))


def test_problem_is_a_complete_contact_problem():
    """Simulator.problem fills the frozen dataclass's __dict__ directly: every field, nothing else."""
    import dataclasses

    from contact_laws.base import ContactProblem

    sim, q, v = build(load_scenario(SCENARIOS / "rocker_bogie_flat_sand.toml", law="bekker"))
    sim.data.compute(q, v)
    cs = sim.contact.compute(sim.data, v)
    p = sim.problem(cs, 0.25)
    names = [f.name for f in dataclasses.fields(ContactProblem)]
    assert sorted(vars(p)) == sorted(names)
    ref = ContactProblem(**{n: getattr(p, n) for n in names})
    assert all(getattr(ref, n) is getattr(p, n) for n in names)
    assert p.t == 0.25 and p.h == sim.h and p.nw == sim.nw
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.h = 1.0


def test_compiled_step_reports_speed_and_power():
    """max |v| and τ·v from the kernel equal NumPy's; a non-finite v is reported as NaN."""
    sim, q, v = build(load_scenario(SCENARIOS / "rocker_bogie_flat_sand.toml", law="bekker"))
    res = sim.step(q, v, 0.0, sim.initial_state())
    assert res.v_abs_max == np.abs(res.v).max()
    assert res.power == pytest.approx(float(res.tau @ res.v), rel=1e-12, abs=1e-12)
    v_bad = v.copy()
    v_bad[7] = np.nan
    bad = sim.step(q, v_bad, 0.0, sim.initial_state())
    assert np.isnan(bad.v_abs_max)
    from rover_sim.integrator import SimulationDiverged

    with pytest.raises(SimulationDiverged, match="not finite"):
        sim.check(1, 1e-3, bad.q, bad.v, bad.v_abs_max)
