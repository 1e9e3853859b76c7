"""Oracles for the step (rover_sim.step, rover_sim.actuation, rover_sim.simulator).

Each oracle is written from DESIGN §4 and the actuation docstring, with Pinocchio's own
algorithms and NumPy's dense solvers, and never calls the kernel it checks:

- the configuration update against ``pin.integrate``;
- the actuation against the command formulas;
- one whole step against the dense KKT system solved with ``numpy.linalg.lstsq`` (M from
  ``pin.crba``, c from ``pin.rnea`` at zero acceleration, the law's output from the law's own
  ``evaluate`` on the step's contact, f, D and b̂ from the formulas);
- the fused step (one compiled call) against the generic path (the same kernels with the law
  called from Python) for every built-in law.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from contact_laws import available_laws
from rover_sim import step as S
from rover_sim.actuation import Actuation, JointCommand, Schedule, actuate
from rover_sim.model import load_rover
from rover_sim.run import Run, TraceRecorder, run
from rover_sim.scenario import build, load_scenario
from rover_sim.simulator import Simulator

from .conftest import SCENARIOS, URDF

TOL = {
    "integrate": 1e-13,       # q ⊕ dq against pin.integrate: a few ulps of the quaternion/translation
    "actuation": 1e-12,       # f, D, b against the formulas: round-off of one division by h
    "dv": 1e-9,               # m/s, rad/s: Δv of one step against the dense KKT solve (M ~ 1e2 kg, h 1e-3)
    "lam_rel": 1e-7,          # applied wheel wrench, relative to the largest component
    # fused against generic path: the same kernels, bit-identical but for coulomb when no wheel
    # touches (the generic path then skips the Delassus build and factors M̃ in the other order:
    # 2.3e-12 measured on the rocker-bogie)
    "fused_rel": 1e-11,
}

CASES = [("rocker_bogie_flat_sand.toml", 300), ("four_wheel_skid_turn.toml", 200),
         ("single_wheel_slip_sweep.toml", 200)]


def _overrides(law, scenario):
    # ideal rolling cannot slip: a test bed that prescribes 20 % slip contradicts it
    return ["testbed.slip=0.0"] if (law == "ideal_rolling" and "single_wheel" in scenario) else []


@pytest.mark.interp
@pytest.mark.parametrize("name", ["rocker_bogie", "four_wheel", "single_wheel_testbed"])
def test_integrate_matches_pinocchio(name):
    model = load_rover(URDF[name])
    pm = model.pin_model
    jt = S.joint_table(pm)
    assert jt is not None
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = pin.randomConfiguration(pm, -np.ones(pm.nq), np.ones(pm.nq)) if not model.floating else \
            pin.integrate(pm, pin.neutral(pm), rng.normal(size=pm.nv))
        for scale in (1e-6, 1e-3, 0.5):          # Taylor branch, typical step, a large rotation
            dq = scale * rng.normal(size=pm.nv)
            out = np.empty(pm.nq)
            S.integrate_q(q, dq, jt, out)
            assert np.max(np.abs(out - pin.integrate(pm, q, dq))) <= TOL["integrate"]


@pytest.mark.interp
def test_actuation_matches_the_formulas():
    model = load_rover(URDF["rocker_bogie"])
    wheels = tuple(w.joint for w in model.wheels)
    steer = "left_front_steer_joint"
    cmds = [JointCommand("speed", wheels[:3], Schedule((0.0, 1.0), (0.0, 2.0)), gain=30.0, limit=5.0),
            JointCommand("torque", wheels[3:], Schedule.constant(1.5)),
            JointCommand("hold", (steer,), Schedule((0.0, 2.0), (0.0, 0.4))),
            JointCommand("velocity", ("right_front_steer_joint",), Schedule.constant(0.1))]
    act = Actuation(model, cmds)
    rng = np.random.default_rng(2)
    h, alpha, t = 1e-3, 0.2, 0.37
    q = pin.integrate(model.pin_model, model.neutral(), 0.1 * rng.normal(size=model.nv))
    v = rng.normal(size=model.nv)
    v[model.iv(wheels[0])] = 100.0                        # saturates: τ = ±limit, no damping
    f, D, b = np.empty(model.nv), np.empty(model.nv), np.empty(act.n_rows)
    val, rate = act.values(t, h)
    actuate(q, v, val, rate, h, alpha, act.ops, act.vals, f, D, b)
    f_ref, D_ref, b_ref = np.zeros(model.nv), np.zeros(model.nv), {}
    for j in wheels[:3]:
        tau = 30.0 * (2.0 * (t + h) - v[model.iv(j)])
        sat = abs(tau) >= 5.0
        f_ref[model.iv(j)] = math.copysign(5.0, tau) if sat else tau
        D_ref[model.iv(j)] = 0.0 if sat else 30.0
    for j in wheels[3:]:
        f_ref[model.iv(j)] = 1.5
    b_ref[f"hold:{steer}"] = 0.2 + alpha * (0.2 * (t + h) - q[model.iq(steer)]) / h
    b_ref["velocity:right_front_steer_joint"] = 0.1
    for mm in model.mimics:
        phi = q[model.iq(mm.joint)] - mm.multiplier * q[model.iq(mm.mimicked)] - mm.offset
        b_ref[f"mimic:{mm.joint}"] = -alpha * phi / h
    assert np.max(np.abs(f - f_ref)) <= TOL["actuation"] * max(1.0, float(np.max(np.abs(f_ref))))
    assert np.array_equal(D, D_ref)
    assert set(act.row_names) == set(b_ref)
    for i, name in enumerate(act.row_names):
        assert abs(b[i] - b_ref[name]) <= TOL["actuation"] * max(1.0, abs(b_ref[name]))
        row = act.A_J[i]
        jn = name.split(":", 1)[1]
        assert row[model.iv(jn)] == 1.0


def _schedule_ref(times, values, t):
    """Piecewise linear through the knots, held outside (the Schedule docstring), by np.interp."""
    return float(np.interp(t, times, values))


@pytest.mark.interp
def test_command_values_match_the_schedules_mirrored_wheels_included():
    """``Actuation.values(t, h)``: each command's schedule at t + h (t for torque), its slope at t
    for holds (0 otherwise), and a negated copy for the wheels whose spin is mirrored — before,
    at and after the knots (from the last knot on, the constant arrays)."""
    model = load_rover(str(Path(__file__).parent / "robots" / "mirror4.urdf"))
    speed = Schedule((0.0, 0.5, 1.5), (0.0, 0.3, 0.8))
    torque = Schedule((0.2, 1.0), (1.0, -2.0))
    mirrored = [w.joint for w in model.wheels if w.sign < 0]
    plain = [w.joint for w in model.wheels if w.sign > 0]
    cmds = [JointCommand("speed", (mirrored[0], plain[0]), speed),
            JointCommand("torque", (mirrored[1], plain[1]), torque)]
    act = Actuation(model, cmds)
    h = 1e-3
    knots = sorted(set(speed.times + torque.times))
    for t in [0.0, 0.1, 0.2, 0.4999, 0.5, 0.77, 1.0 - h, 1.0, 1.49, 1.5, 1.7, 3.0] + knots:
        val, rate = act.values(t, h)
        ref = [_schedule_ref(speed.times, speed.values, t + h),
               _schedule_ref(torque.times, torque.values, t)]
        assert val.shape == rate.shape == (4,)            # two commands, two negated copies
        assert val[:2].tolist() == pytest.approx(ref, abs=1e-15), t
        assert val[2:].tolist() == [-val[0], -val[1]], t   # the mirrored wheels' copies
        assert np.all(rate == 0.0)                        # no hold command
    assert act.values(3.0, h)[0] is act.values(4.0, h)[0]     # past the last knot: one array


@pytest.mark.interp
def test_hold_rates_and_constant_schedules():
    model = load_rover(URDF["rocker_bogie"])
    wheels = tuple(w.joint for w in model.wheels)
    ramp = Schedule((0.0, 2.0), (0.0, 0.4))
    cmds = [JointCommand("speed", wheels, Schedule.constant(0.8)),
            JointCommand("hold", ("left_front_steer_joint",), ramp),
            JointCommand("hold", ("right_front_steer_joint",), Schedule.constant(0.1))]
    act = Actuation(model, cmds)
    for t in (0.0, 0.3, 1.999, 2.0, 2.5):
        val, rate = act.values(t, 1e-3)
        assert val.tolist() == pytest.approx([0.8, _schedule_ref(ramp.times, ramp.values, t + 1e-3),
                                              0.1], abs=1e-15)
        assert rate.tolist() == [0.0, 0.2 if t < 2.0 else 0.0, 0.0]


def test_hold_of_a_continuous_joint_goes_the_short_way_round():
    model = load_rover(URDF["rocker_bogie"])
    j = model.wheels[0].joint                             # continuous: q = (cos θ, sin θ)
    act = Actuation(model, [JointCommand("hold", (j,), Schedule.constant(math.pi - 0.1))])
    q = model.neutral()
    th = -math.pi + 0.1                                   # 0.2 rad away the short way
    q[model.iq(j)], q[model.iq(j) + 1] = math.cos(th), math.sin(th)
    f, D, b = np.empty(model.nv), np.empty(model.nv), np.empty(act.n_rows)
    val, rate = act.values(0.0, 1e-3)
    actuate(q, np.zeros(model.nv), val, rate, 1e-3, 0.2, act.ops, act.vals, f, D, b)
    i = act.row_names.index(f"hold:{j}")
    assert b[i] == pytest.approx(0.2 * (-0.2) / 1e-3, rel=1e-9)


def _dense_step(sim, data_before, q, v, t, state):
    """v_{k+1} and the applied wrench from the dense KKT system (DESIGN §4), built from scratch."""
    m, h = sim.model, sim.h
    pm = m.pin_model
    pd = pm.createData()
    M = pin.crba(pm, pd, q)
    M = np.triu(M) + np.triu(M, 1).T
    c = pin.rnea(pm, pd, q, v, np.zeros(m.nv))
    cs = data_before.contact.copy()
    A_w, u_c = cs.A_w, cs.u_c
    # actuation from the formulas (speed servos and holds of the scenario; mimic rows)
    f, D, rows, b = np.zeros(m.nv), np.zeros(m.nv), [], []
    for mm in m.mimics:
        r = np.zeros(m.nv)
        r[m.iv(mm.joint)], r[m.iv(mm.mimicked)] = 1.0, -mm.multiplier
        rows.append(r)
        b.append(-sim.baumgarte * (q[m.iq(mm.joint)] - mm.multiplier * q[m.iq(mm.mimicked)] - mm.offset) / h)
    for cmd in sim.commands:
        for j in cmd.joints:
            iv, iq = m.iv(j), m.iq(j)
            if cmd.kind == "speed":
                tau = cmd.gain * (cmd.value(t + h) - v[iv])
                if abs(tau) >= cmd.limit:
                    f[iv] += math.copysign(cmd.limit, tau)
                else:
                    f[iv] += tau
                    D[iv] += cmd.gain
            elif cmd.kind == "torque":
                f[iv] += cmd.value(t)
            else:
                r = np.zeros(m.nv)
                r[iv] = 1.0
                rows.append(r)
                if cmd.kind == "velocity":
                    b.append(cmd.value(t + h))
                else:
                    b.append(cmd.value.rate(t) + sim.baumgarte * (cmd.value(t + h) - q[iq]) / h)
    out = sim.law.evaluate(sim.problem(cs, t, sim.dynamics(data_before) if sim.law.needs_dynamics else None),
                           sim.law_state(state))
    lam = out.lam_w
    G = out.G if out.G is not None else np.zeros((sim.nw, 6, 6))
    Gb = np.zeros((6 * sim.nw, 6 * sim.nw))
    for i in range(sim.nw):
        Gb[6 * i:6 * i + 6, 6 * i:6 * i + 6] = G[i]
    Mt = M + h * np.diag(D) - h * A_w.T @ Gb @ A_w
    A = np.array(rows).reshape(-1, m.nv)
    bb = np.array(b)
    if out.rows is not None:                              # all candidate rows active (no lift-off here)
        sel = np.flatnonzero(out.rows.mask.ravel())
        A = np.vstack([A, A_w[sel]])
        bb = np.concatenate([bb, out.rows.target.ravel()[sel]])
    n, k = m.nv, A.shape[0]
    K = np.zeros((n + k, n + k))
    K[:n, :n], K[:n, n:], K[n:, :n] = Mt, -A.T, A
    rhs = np.concatenate([h * (f - c + A_w.T @ lam.ravel()), bb - A @ v])
    x = np.linalg.lstsq(K, rhs, rcond=None)[0]            # min-norm: redundant rows stay solvable
    v_next = v + x[:n]
    u_next = (A_w @ v_next).reshape(sim.nw, 6)
    lam_applied = lam + np.einsum("iab,ib->ia", G, u_next - u_c)
    return v_next, lam_applied, out.rows is not None


@pytest.mark.parametrize("law", ["bekker", "visco_elastic", "coulomb", "elastoplastic"])
@pytest.mark.parametrize("scenario,n_steps", CASES)
def test_step_matches_the_dense_kkt_solve(scenario, n_steps, law):
    r = build(load_scenario(SCENARIOS / scenario, _overrides(law, scenario), law=law))
    sim = r.sim
    data = sim.create_data()
    data.reset(r.q0, r.v0)
    for k in range(n_steps):
        q, v, t, state = data.q.copy(), data.v.copy(), data.t, data.state
        sim.advance(data)
        if k % 50 == 0:
            v_ref, lam_ref, _ = _dense_step(sim, data, q, v, t, state if state is not None else sim.initial_state())
            assert np.max(np.abs(data.v - v_ref)) <= TOL["dv"], (k, np.max(np.abs(data.v - v_ref)))
            if law != "coulomb":   # coulomb's force is its own velocity-level solve: compared below
                scale = max(float(np.max(np.abs(lam_ref))), 1e-6)
                assert np.max(np.abs(data.lam_out - lam_ref)) <= TOL["lam_rel"] * scale


@pytest.mark.parametrize("law", sorted(available_laws()))   # every registered law, plug-ins too
@pytest.mark.parametrize("scenario,n_steps", CASES)
def test_fused_step_equals_the_generic_path(scenario, n_steps, law, monkeypatch):
    scn = load_scenario(SCENARIOS / scenario, _overrides(law, scenario), law=law)
    fused = build(scn)
    if not fused.sim.fused:
        pytest.skip(f"law '{law}' has no kernel: it always takes the generic path")
    generic = build(scn)
    object.__setattr__(generic.sim, "_fused", None)       # the same simulator, the Python glue
    generic = Run(generic.sim, generic.q0, generic.v0, n_steps, 10)
    fused = Run(fused.sim, fused.q0, fused.v0, n_steps, 10)
    traces = []
    for rr in (fused, generic):
        rec = TraceRecorder()
        run(rr, [rec])
        traces.append(rec.result())
    a, b = traces
    for key in ("q", "v", "wheel_force", "row_force", "joint_effort"):
        if not b[key].size:
            continue
        scale = max(float(np.max(np.abs(b[key]))), 1e-9)
        assert np.max(np.abs(a[key] - b[key])) <= TOL["fused_rel"] * scale, key


def test_simulator_is_constant_and_data_is_the_workspace():
    r = build(load_scenario(SCENARIOS / "rocker_bogie_flat_sand.toml", ["sim.duration=0.05"]))
    sim = r.sim
    before = dict(vars(sim))
    d1, d2 = sim.create_data(), sim.create_data()
    for d in (d1, d2):
        run(r, [], data=d)
    assert np.array_equal(d1.q, d2.q) and np.array_equal(d1.v, d2.v)   # deterministic, independent
    assert vars(sim).keys() == before.keys()
    assert all(vars(sim)[k] is before[k] for k in before)
    # Pinocchio's storage does not move: the data's cached views are its M, nle and J
    pd = d1.rover.pin_data
    assert np.shares_memory(d1.M, pd.M) and np.shares_memory(d1.J, pd.J)


def test_simulator_without_a_joint_table_uses_pinocchio_integrate(monkeypatch):
    monkeypatch.setattr(S, "joint_table", lambda pm: None)
    r = build(load_scenario(SCENARIOS / "rocker_bogie_flat_sand.toml", ["sim.duration=0.1"]))
    assert not r.sim.fused
    ref = build(load_scenario(SCENARIOS / "rocker_bogie_flat_sand.toml", ["sim.duration=0.1"]))
    monkeypatch.undo()
    d_a, d_b = run(r), run(Run(ref.sim, ref.q0, ref.v0, r.n_steps))
    assert np.max(np.abs(d_a.q - d_b.q)) <= 1e-9


def test_rank_check_refuses_contradictory_rows_and_keeps_redundant_ones():
    from rover_sim.simulator import ContradictoryConstraints

    # ideal rolling on a rig that prescribes 20 % slip: the rolling row v_t = 0 cannot hold with
    # the carriage and spin rows; at 0 % slip the same rows agree
    bad = build(load_scenario(SCENARIOS / "single_wheel_slip_sweep.toml", ["testbed.slip=0.2"],
                              law="ideal_rolling"))
    with pytest.raises(ContradictoryConstraints, match="contradict"):
        run(Run(bad.sim, bad.q0, bad.v0, 200))
    good = build(load_scenario(SCENARIOS / "single_wheel_slip_sweep.toml", ["testbed.slip=0.0"],
                               law="ideal_rolling"))
    run(Run(good.sim, good.q0, good.v0, 200))
    # six rolling wheels on one chassis: redundant rows that agree (rank < rows) pass
    rb = build(load_scenario(SCENARIOS / "rocker_bogie_flat_sand.toml", law="ideal_rolling"))
    run(Run(rb.sim, rb.q0, rb.v0, 200))


# ------------------------------------------- the step with joint limits, friction, body contact
_EXTRA_CASES = {
    # the caster sphere and the chassis box of a two-wheel robot (body contacts from step 0)
    "caster": ('urdf = "{robots}/caster_bot.urdf"', '[[commands]]\nkind = "speed"\njoints = "wheels"\n'
               'value = 3.0\ngain = 20.0\nlimit = 10.0\n', 0.1),
    # a pendulum pushed onto its +0.5 rad stop by a torque (a limit row from the first steps)
    "limit": ('urdf = "{robots}/pendulum_limited.urdf"', '[[commands]]\nkind = "torque"\n'
              'joints = ["arm_joint"]\nvalue = 20.0\n', None),
    # friction and damping (turntable) driven through its friction torque
    "friction": ('urdf = "{robots}/turntable_friction.urdf"', '[[commands]]\nkind = "torque"\n'
                 'joints = ["arm_joint"]\ntimes = [0.0, 0.2]\nvalues = [0.0, 4.0]\n', None),
}


def _extra_scenario(tmp_path, case, law):
    from pathlib import Path
    robots = Path(__file__).parent / "robots" / "contact"
    model, cmds, _ = _EXTRA_CASES[case]
    text = (f'name = "extra_{case}"\n[model]\n{model.format(robots=robots)}\n[terrain]\nkind = "flat"\n'
            f'[soil]\npreset = "dry_sand"\n[contact]\nlaw = "{law}"\n[sim]\ndt = 0.001\n'
            f'duration = 0.3\n{cmds}')
    p = tmp_path / f"{case}.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("law", sorted(available_laws()))
@pytest.mark.parametrize("case", sorted(_EXTRA_CASES))
def test_fused_step_equals_the_generic_path_with_limits_friction_and_body_contact(case, law,
                                                                                  tmp_path):
    scn = load_scenario(_extra_scenario(tmp_path, case, law))
    fused = build(scn)
    if not fused.sim.fused:
        pytest.skip(f"law '{law}' has no kernel: it always takes the generic path")
    generic = build(scn)
    object.__setattr__(generic.sim, "_fused", None)
    runs = [Run(rr.sim, rr.q0, rr.v0, 250, 10) for rr in (fused, generic)]
    traces = []
    for rr in runs:
        rec = TraceRecorder()
        run(rr, [rec])
        traces.append(rec.result())
    a, b = traces
    if case == "caster":
        assert b["body_in_contact"][1:, 1].all()           # the caster touches after landing
    for key in ("q", "v", "joint_effort", "body_force"):
        if key not in b.channels or not b[key].size:
            continue
        scale = max(float(np.max(np.abs(b[key]))), 1e-9)
        assert np.max(np.abs(a[key] - b[key])) <= TOL["fused_rel"] * scale, key
