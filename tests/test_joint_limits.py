"""Joint limits, joint damping and joint friction in the step (rover_sim.body_contact), each
against a closed form or a conservation law that does not come from the step:

- a limited revolute and a limited prismatic joint pushed past their limits by gravity, an
  initial swing or a torque: |q| never passes the limit (to round-off), the limit's impulse does
  no positive work, and at rest its force equals the static load (τ − m g L sin q_max, m g);
- damping: the free decay of a vertical-axis arm, exp(−d t / I) (and the implicit step's exact
  discrete form (1 + h d / I)^−k);
- friction: a torque below the friction torque leaves the joint still, one above it gives the
  closed-form acceleration (τ − F) / I;
- ``[model] joints``: ``free`` ignores the limits, ``held`` holds the joint; the warning for a
  joint that sits at its limit most of a run.

The robots are in tests/robots/contact/ (a 2 kg point-like mass at 0.5 m: I = 0.5001 kg m²).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from contact_laws.base import make_law
from rover_sim.actuation import JointCommand, Schedule
from rover_sim.body_contact import limit_warnings
from rover_sim.model import load_rover
from rover_sim.run import Run, TraceRecorder, run
from rover_sim.simulator import Simulator
from rover_sim.terrain import Flat

ROBOTS = Path(__file__).parent / "robots" / "contact"
H = 1e-3
M_ARM, L_ARM = 2.0, 0.5
I_ARM = M_ARM * L_ARM ** 2 + 1e-4          # kg m², about the joint axis
G = 9.81

TOL = {
    "limit": 1e-9,            # rad or m past the limit: the speculative row allows none (round-off)
    "limit_work": 1e-9,       # J: positive work of a limit's impulse over a run (none in theory)
    "static_force_rel": 1e-6,  # the limit force at rest against the static load
    "decay_discrete": 1e-12,  # relative: the implicit step's own closed form (1 + h d/I)^-k
    "decay_exp": 1e-3,        # relative: against exp(−d t / I) at h = 1 ms (O(h d/I) = 5e-4 per unit time)
    "stick": 1e-12,           # rad: a joint whose torque is below its friction does not move
    "accel_rel": 1e-9,        # (τ − F)/I from the velocity after 1 s
}


def _sim(urdf, commands=(), modes=None):
    model = load_rover(ROBOTS / urdf)
    return Simulator(model, Flat(), make_law("visco_elastic"), commands, h=H, gravity=G,
                     joint_modes=modes)


def _steps(sim, q, v, n, record=None):
    """Advance n steps from (q, v); ``record(data)`` after each."""
    d = sim.create_data()
    d.reset(q, v)
    for _ in range(n):
        sim.advance(d)
        if record is not None:
            record(d)
    return d


def _limit_work(sim, d):
    """Power of the limit rows over the step just taken: Σ μ_k a_k·v_{k+1} / h (W)."""
    ex = sim.extras
    mu = ex.box_impulses(d.xw)
    box = ex.xi[6:6 + 3 * ex.n_box].reshape(ex.n_box, 3)
    P = 0.0
    for k in range(ex.n_box):
        iv, kind = box[k, 0], box[k, 2]
        sgn = 1.0 if kind == 0 else -1.0
        P += mu[k] * sgn * d.v[iv] / sim.h
    return P


def test_revolute_limit_holds_a_swing_and_does_no_work():
    sim = _sim("pendulum_limited.urdf")
    iq, iv = sim.model.iq("arm_joint"), sim.model.iv("arm_joint")
    q0 = sim.model.neutral()
    v0 = np.zeros(sim.model.nv)
    v0[iv] = 3.0     # ½ I ω² = 2.25 J > m g L (1 − cos 0.5) = 1.21 J: free, it would pass 0.5 rad
    qs, work = [], []
    _steps(sim, q0, v0, 3000, lambda d: (qs.append(d.q[iq]), work.append(_limit_work(sim, d) * H)))
    qs = np.array(qs)
    assert qs.max() > 0.5 - 1e-6 and qs.min() < -0.5 + 1e-6     # it reaches both stops
    assert np.max(np.abs(qs)) <= 0.5 + TOL["limit"]
    assert np.sum(np.maximum(work, 0.0)) <= TOL["limit_work"]
    assert np.sum(work) < -0.1          # the stop takes energy out (an inelastic impact)


def test_free_joint_ignores_the_limit():
    sim = _sim("pendulum_limited.urdf", modes={"arm_joint": "free"})
    iq, iv = sim.model.iq("arm_joint"), sim.model.iv("arm_joint")
    v0 = np.zeros(sim.model.nv)
    v0[iv] = 3.0
    qs = []
    _steps(sim, sim.model.neutral(), v0, 1500, lambda d: qs.append(d.q[iq]))
    # energy: cos q_max = 1 − ½ I ω² / (m g L)
    q_max = math.acos(1.0 - 0.5 * I_ARM * 9.0 / (M_ARM * G * L_ARM))
    assert max(qs) == pytest.approx(q_max, abs=1e-2)


def test_revolute_limit_force_is_the_static_load():
    tau = 20.0
    sim = _sim("pendulum_limited.urdf",
               [JointCommand("torque", ("arm_joint",), Schedule.constant(tau))])
    iq = sim.model.iq("arm_joint")
    d = _steps(sim, sim.model.neutral(), np.zeros(sim.model.nv), 2000)
    assert d.q[iq] == pytest.approx(0.5, abs=TOL["limit"])
    mu = sim.extras.box_impulses(d.xw)
    lam = mu.max() / H                    # the upper row's force, N·m
    assert lam == pytest.approx(tau - M_ARM * G * L_ARM * math.sin(0.5), rel=TOL["static_force_rel"])


def test_prismatic_limit_carries_the_weight():
    sim = _sim("slider_limited.urdf")
    iq = sim.model.iq("arm_joint")
    d = _steps(sim, sim.model.neutral(), np.zeros(sim.model.nv), 800)     # falls 0.2 m in 0.2 s
    assert d.q[iq] == pytest.approx(-0.2, abs=TOL["limit"])
    assert sim.extras.box_impulses(d.xw).max() / H == pytest.approx(M_ARM * G, rel=TOL["static_force_rel"])


def test_damped_joint_decays_as_the_closed_form():
    sim = _sim("turntable_damped.urdf")
    iv = sim.model.iv("arm_joint")
    d_ = 0.25
    v0 = np.zeros(sim.model.nv)
    v0[iv] = 2.0
    w = []
    _steps(sim, sim.model.neutral(), v0, 2000, lambda d: w.append(d.v[iv]))
    w = np.array(w)
    k = np.arange(1, len(w) + 1)
    np.testing.assert_allclose(w, 2.0 * (1.0 + H * d_ / I_ARM) ** -k, rtol=TOL["decay_discrete"])
    np.testing.assert_allclose(w, 2.0 * np.exp(-d_ * k * H / I_ARM), rtol=TOL["decay_exp"])


def test_damping_is_not_an_actuator_effort():
    sim = _sim("turntable_damped.urdf")
    iv = sim.model.iv("arm_joint")
    v0 = np.zeros(sim.model.nv)
    v0[iv] = 2.0
    d = _steps(sim, sim.model.neutral(), v0, 10)
    assert d.tau[iv] == 0.0 and d.power == 0.0


@pytest.mark.parametrize("tau", [0.5, 1.5, 1.99])
def test_friction_holds_below_its_torque(tau):
    sim = _sim("turntable_friction.urdf",
               [JointCommand("torque", ("arm_joint",), Schedule.constant(tau))])
    iq = sim.model.iq("arm_joint")
    d = _steps(sim, sim.model.neutral(), np.zeros(sim.model.nv), 1000)
    assert abs(d.q[iq]) <= TOL["stick"]
    box = sim.extras.xi[6:6 + 3 * sim.extras.n_box].reshape(-1, 3)
    k = int(np.flatnonzero(box[:, 2] == 2)[0])     # the friction row
    assert sim.extras.box_impulses(d.xw)[k] / H == pytest.approx(-tau, rel=1e-9)   # holds exactly τ


@pytest.mark.parametrize("tau", [2.5, 4.0, -3.0])
def test_friction_above_its_torque_gives_the_closed_form_acceleration(tau):
    F = 2.0
    sim = _sim("turntable_friction.urdf",
               [JointCommand("torque", ("arm_joint",), Schedule.constant(tau))])
    iv = sim.model.iv("arm_joint")
    d = _steps(sim, sim.model.neutral(), np.zeros(sim.model.nv), 1000)
    a = (tau - math.copysign(F, tau)) / I_ARM
    assert d.v[iv] == pytest.approx(a * 1.0, rel=TOL["accel_rel"])


def test_friction_stops_a_spinning_joint_in_the_closed_form_time():
    F = 2.0
    sim = _sim("turntable_friction.urdf")
    iv = sim.model.iv("arm_joint")
    v0 = np.zeros(sim.model.nv)
    v0[iv] = 3.0
    w = []
    _steps(sim, sim.model.neutral(), v0, 1200, lambda d: w.append(d.v[iv]))
    w = np.array(w)
    t_stop = 3.0 * I_ARM / F                     # ω0 I / F = 0.750 s
    still = np.abs(w) <= 1e-9                   # the stick row holds v to its regularisation
    k_stop = int(np.argmax(still))
    assert (k_stop + 1) * H == pytest.approx(t_stop, abs=H)
    assert np.all(still[k_stop:])               # then it sticks: no sign-function chatter


def test_warning_for_a_joint_resting_on_its_limit():
    sim = _sim("slider_limited.urdf")
    rec = TraceRecorder(10)
    run(Run(sim, sim.model.neutral(), np.zeros(sim.model.nv), 1000, 10), [rec])
    warns = limit_warnings(sim, rec.result())
    assert len(warns) == 1 and "arm_joint" in warns[0] and "lower limit -0.2" in warns[0]
    sim_up = _sim("pendulum_limited.urdf")       # a swing that touches the stops: no warning
    v0 = np.zeros(sim_up.model.nv)
    v0[sim_up.model.iv("arm_joint")] = 1.0
    rec = TraceRecorder(10)
    run(Run(sim_up, sim_up.model.neutral(), v0, 1000, 10), [rec])
    assert limit_warnings(sim_up, rec.result()) == []


def test_run_lists_every_movable_non_wheel_joint_with_its_treatment():
    from rover_sim.body_contact import joint_lines
    from rover_sim.scenario import build, load_scenario

    root = Path(__file__).resolve().parents[1]
    r = build(load_scenario(root / "scenarios" / "rocker_bogie_flat_sand.toml",
                            ["model.joints.left_bogie_joint='free'"]))
    lines = joint_lines(r.sim)
    wheels = {w.joint for w in r.sim.model.wheels}
    movable = [j for j in r.sim.model.joint_index if j not in wheels and j != "root_joint"]
    assert len(lines) == len(movable) == 8     # rockers, bogies, four steering joints
    by = {ln.split()[1]: ln for ln in lines}
    assert "limits [-0.6, 0.6] rad enforced" in by["left_rocker_joint"]
    assert "mimics left_rocker_joint" in by["right_rocker_joint"]
    assert "free (URDF limits" in by["left_bogie_joint"]
    assert "held at its initial position" in by["left_front_steer_joint"]


def test_unknown_joint_or_mode_is_a_scenario_error():
    from rover_sim.scenario import ScenarioError, build, load_scenario

    root = Path(__file__).resolve().parents[1]
    for override, field in (("model.joints.nope='free'", "model.joints.nope"),
                            ("model.joints.left_bogie_joint='loose'", "model.joints.left_bogie_joint")):
        with pytest.raises(ScenarioError, match=field):
            build(load_scenario(root / "scenarios" / "rocker_bogie_flat_sand.toml", [override]))


def test_mimic_pair_on_its_limits_redundant_rows_stay_solvable():
    """The rocker–bogie's differential (right = −left) pushed onto the rockers' ±0.6 rad stops:
    the two limit rows and the mimic row are redundant (rank 1 on these columns); the step
    solves them (regularised Schur complement), both rockers stop at the limit, the differential
    holds."""
    root = Path(__file__).resolve().parents[1]
    model = load_rover(root / "models" / "urdf" / "rocker_bogie.urdf")
    cmds = [JointCommand("torque", ("left_rocker_joint",), Schedule.constant(30.0))]
    sim = Simulator(model, Flat(-1e3), make_law("null"), cmds, h=H, gravity=0.0)
    ql, qr = model.iq("left_rocker_joint"), model.iq("right_rocker_joint")
    d = _steps(sim, model.neutral(), np.zeros(model.nv), 1500)
    assert d.q[ql] == pytest.approx(0.6, abs=1e-6)
    assert d.q[qr] == pytest.approx(-0.6, abs=1e-6)
    assert abs(d.q[ql] + d.q[qr]) < 1e-9


def test_a_joint_started_far_past_its_limit_returns_at_the_capped_speed():
    """Baumgarte's α g/h would fling a joint that starts 2 rad past its stop (≈ 400 rad/s at
    h = 1 ms); the recovery speed is capped at LIMIT_RECOVERY_MAX: the first step comes back at
    exactly that speed (gravity then pulls it on towards the stop, and it ends inside its limits)."""
    from rover_sim.body_contact import LIMIT_RECOVERY_MAX

    sim = _sim("pendulum_limited.urdf")
    iq, iv = sim.model.iq("arm_joint"), sim.model.iv("arm_joint")
    q0 = sim.model.neutral()
    q0[iq] = 2.5                                # 2 rad past the +0.5 rad stop
    speeds, qs = [], []
    _steps(sim, q0, np.zeros(sim.model.nv), 4000,
           lambda d: (speeds.append(abs(d.v[iv])), qs.append(d.q[iq])))
    assert speeds[0] == pytest.approx(LIMIT_RECOVERY_MAX, rel=1e-6)
    assert np.all(np.abs(qs[-500:]) <= 0.5 + TOL["limit"])
