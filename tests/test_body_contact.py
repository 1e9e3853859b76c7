"""Rigid contact of every non-wheel collision shape with the terrain (rover_sim.body_contact),
against closed forms and an independent check of the step's own conditions:

- a box dropped on flat ground rests at its half height, the rest depth m g / (n k_n) of its
  n = 9 bottom points, and penetrates by less than 1 mm while landing;
- on a slope it sticks below atan μ and slides above it with a = g (sin θ − μ cos θ);
- one step's forces satisfy the contact conditions, recomputed here with dense NumPy from the
  step's output (normal spring law at u_{k+1}, ‖F_T‖ ≤ μ F_n, sliding against the slip);
- a two-wheel robot with a caster sphere drives with its body level (without body contact it
  tips back through the ground);
- a mesh collision gets its bounding box;
- the high-centring scenario: the chassis lands on the ridge, the wheels lose the ground, the
  rover stops; exit 0 with a warning, body_in_contact in the trace.
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from contact_laws.base import make_law
from rover_sim.actuation import JointCommand, Schedule
from rover_sim.body_contact import BodyContactParams, read_shapes
from rover_sim.model import load_rover
from rover_sim.simulator import Simulator
from rover_sim.terrain import Flat, Slope

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "tests" / "robots" / "contact"
H, G, MU = 1e-3, 9.81, 0.6

TOL = {
    "rest_height": 1e-7,     # m: the box's rest height against 0.1 − m g / (9 k_n)
    "landing_depth": 1e-3,   # m: deepest point while landing from 5 cm (k_n = 1e7 N/m per point)
    "stick_travel": 1e-4,    # m in 1 s below atan μ: the landing's slip and the anchors' F/k_t
    "creep": 1e-10,          # m from 0.5 s to 1 s: true stiction, no creeping regularisation
    "slide_accel_rel": 1e-3,  # relative, a = g (sin θ − μ cos θ) from v(1 s) − v(0.5 s)
    "conditions": 1e-9,      # relative: the contact conditions recomputed from the step's output
    "level_deg": 3.0,        # deg: the caster robot's body pitch while driving
    "rolling_rel": 5e-3,     # a rolling ball's / cylinder's speed at h = 1 ms (first order in h)
}


def _box_sim(terrain, law="visco_elastic"):
    return Simulator(load_rover(ROBOTS / "box_drop.urdf"), terrain, make_law(law), h=H, gravity=G)


def _on_slope(model, th, lift=0.0):
    q = model.neutral()
    n = np.array([-math.sin(th), 0.0, math.cos(th)])
    q[:3] = (0.1 + lift) * n
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, -th, 0.0)).coeffs()
    return q


def test_box_rests_at_its_half_height():
    sim = _box_sim(Flat())
    m = sim.model.total_mass
    d = sim.create_data()
    q = sim.model.neutral()
    q[2] = 0.15
    d.reset(q, np.zeros(sim.model.nv))
    deepest = 0.0
    for _ in range(1000):
        sim.advance(d)
        deepest = max(deepest, sim.extras.workspace(d.xw)[1].max())
    z_rest = 0.1 - m * G / (9 * BodyContactParams().k_n)
    assert d.q[2] == pytest.approx(z_rest, abs=TOL["rest_height"])
    assert deepest <= TOL["landing_depth"]
    assert np.max(np.abs(d.v)) < 1e-9
    inc, F = sim.extras.body_state(d.xw)
    assert inc[0] and F[0] == pytest.approx([0.0, 0.0, m * G], abs=1e-6)


@pytest.mark.parametrize("deg", [20.0, 25.0, 29.5])
def test_box_sticks_on_a_slope_below_atan_mu(deg):
    assert deg < math.degrees(math.atan(MU))
    th = math.radians(deg)
    sim = _box_sim(Slope(angle=th))
    d = sim.create_data()
    q0 = _on_slope(sim.model, th)
    d.reset(q0, np.zeros(sim.model.nv))
    for k in range(1000):
        sim.advance(d)
        if k == 499:
            q_half = d.q.copy()
    # the landing (it starts at zero depth, so with no normal force) may slip a little; then it
    # holds: no creep at all
    assert np.linalg.norm(d.q[:3] - q0[:3]) <= TOL["stick_travel"]
    assert np.linalg.norm(d.q[:3] - q_half[:3]) <= TOL["creep"]
    assert np.max(np.abs(d.v)) < 1e-9


@pytest.mark.parametrize("deg", [32.5, 35.0, 45.0])
def test_box_slides_on_a_slope_above_atan_mu(deg):
    th = math.radians(deg)
    sim = _box_sim(Slope(angle=th))
    d = sim.create_data()
    d.reset(_on_slope(sim.model, th), np.zeros(sim.model.nv))
    v = {}
    for k in range(1, 1001):
        sim.advance(d)
        if k in (500, 1000):
            v[k] = d.v[0]          # along the box's x axis, which lies along the slope
    a = G * (math.sin(th) - MU * math.cos(th))
    assert -(v[1000] - v[500]) / 0.5 == pytest.approx(a, rel=TOL["slide_accel_rel"])


@pytest.mark.parametrize("deg", [25.0, 40.0])
def test_one_step_satisfies_the_contact_conditions(deg):
    """Dense recomputation from the step's output: u_{k+1} = A_C v_{k+1} of each point in
    contact, F_n = max(0, k_n (d − h u_n) − d_n u_n), ‖F_T‖ ≤ μ F_n, and on the cone F_T opposes
    u_T; the generalized force A_Cᵀ F is what moved v (M Δv = h (A_Cᵀ F − c) from Pinocchio)."""
    th = math.radians(deg)
    sim = _box_sim(Slope(angle=th))
    prm = BodyContactParams()
    d = sim.create_data()
    v0 = np.zeros(sim.model.nv)
    v0[0] = -0.3                                    # sliding down (and sticking at 25°: it slows)
    d.reset(_on_slope(sim.model, th, lift=-2e-5), v0)
    for _ in range(5):
        sim.advance(d)
    q, v = d.q.copy(), d.v.copy()
    sim.advance(d)
    _, depth, pts, fr, frc, A_C, _, _ = (np.array(a) for a in sim.extras.workspace(d.xw))
    on = np.flatnonzero(depth > 0)
    assert on.size == 9
    pm = sim.model.pin_model
    pdat = pm.createData()
    pin.computeJointJacobians(pm, pdat, q)
    J = pin.getJointJacobian(pm, pdat, 1, pin.WORLD)       # the box's joint, world-aligned at origin
    gen = np.zeros(sim.model.nv)
    scale = prm.k_n * depth.max() + 1.0
    for c, i in enumerate(on):
        A = fr[i].T @ (J[:3] - pin.skew(pts[i]) @ J[3:])   # rows t, l, n of the point's velocity
        u = A @ d.v
        F = frc[i]
        Fn = max(0.0, prm.k_n * (depth[i] - H * u[2]) - prm.d_n * u[2])
        assert F[2] == pytest.approx(Fn, abs=TOL["conditions"] * scale)
        nT = math.hypot(F[0], F[1])
        assert nT <= MU * F[2] * (1 + 1e-9) + 1e-12
        if nT >= MU * F[2] * (1 - 1e-9) and math.hypot(u[0], u[1]) > 1e-9:   # sliding
            assert F[0] * u[0] + F[1] * u[1] < 0.0
        gen += A.T @ F
    M = pin.crba(pm, pdat, q)
    M = np.triu(M) + np.triu(M, 1).T
    c_ = pin.rnea(pm, pdat, q, v, np.zeros(sim.model.nv))
    np.testing.assert_allclose(M @ (d.v - v), H * (gen - c_), atol=TOL["conditions"] * H * scale)


def _caster_sim(body_contact=None, law="visco_elastic"):
    m = load_rover(ROBOTS / "caster_bot.urdf")
    cmd = [JointCommand("speed", ("left_wheel_joint", "right_wheel_joint"),
                        Schedule((0.0, 1.0), (0.0, 3.0)), gain=20.0, limit=10.0)]
    return Simulator(m, Flat(), make_law(law), cmd, h=H, gravity=G, body_contact=body_contact)


def _pitch_deg(q):
    R = pin.Quaternion(q[3:7]).toRotationMatrix()
    return math.degrees(math.asin(-R[2, 0]))


@pytest.mark.parametrize("law", ["visco_elastic", "coulomb"])
def test_caster_robot_drives_level(law):
    sim = _caster_sim(law=law)
    assert set(sim.extras.body_names) == {"chassis", "caster"}
    d = sim.create_data()
    q = sim.model.neutral()
    q[2] = 0.1
    d.reset(q, np.zeros(sim.model.nv))
    pitch, caster_on = [], []
    for _ in range(3000):
        sim.advance(d)
        pitch.append(_pitch_deg(d.q))
        caster_on.append(sim.extras.body_state(d.xw)[0][1])
    assert max(abs(p) for p in pitch) <= TOL["level_deg"]
    assert np.mean(caster_on) > 0.99                # the caster carries its share throughout
    assert d.q[0] > 0.5                              # 2 s at ≈ 0.3 m/s after the ramp-up
    assert abs(d.v[0]) == pytest.approx(0.3, rel=0.05)


def test_without_body_contact_the_caster_robot_tips_through_the_ground():
    sim = _caster_sim(body_contact=False)
    assert sim.extras.n_pts == 0
    d = sim.create_data()
    q = sim.model.neutral()
    q[2] = 0.1
    d.reset(q, np.zeros(sim.model.nv))
    pitch = []
    for _ in range(1500):
        sim.advance(d)
        pitch.append(abs(_pitch_deg(d.q)))
    assert max(pitch) > 20.0


def test_a_model_without_body_points_takes_the_step_that_compiles_none_of_their_kernels():
    """Without body points the fused step is the ``_box`` variant, whose stage binds no-op stubs
    in place of the body geometry, solve and anchor update (so a first run compiles none of
    them); stepped with the full variant instead, the run is the same bit for bit."""
    from rover_sim import body_contact as bc
    from rover_sim import step as S

    sim = _caster_sim(body_contact=False)
    assert sim._fused is S.step_visco_elastic_box
    assert _caster_sim()._fused is S.step_visco_elastic
    g = S.step_visco_elastic_box.py_func.__globals__
    assert g["EXTRAS_STAGE"] is bc.extras_stage_box and g["EXTRAS_FINISH"] is bc.extras_finish_box
    assert bc.extras_stage_box.py_func.__globals__["GEOMETRY"] is bc._no_geometry
    assert bc.extras_stage_box.py_func.__globals__["BODY_SOLVE"] is bc._no_body_solve
    assert bc.extras_finish_box.py_func.__globals__["BODY_ADVANCE"] is bc._no_body_advance
    runs = []
    for fused in (S.step_visco_elastic_box, S.step_visco_elastic):
        sim._fused = fused                       # (a test's swap: the Simulator is otherwise constant)
        d = sim.create_data()
        q = sim.model.neutral()
        q[2] = 0.1
        d.reset(q, np.zeros(sim.model.nv))
        for _ in range(600):
            sim.advance(d)
        runs.append((d.q.copy(), d.v.copy()))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])


def test_mesh_collision_gets_its_bounding_box(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    trimesh.creation.box(extents=(0.4, 0.2, 0.1)).export(tmp_path / "belly.stl")
    text = (ROBOTS / "caster_bot.urdf").read_text().replace(
        '<collision><origin xyz="0 0 0.02"/><geometry><box size="0.4 0.3 0.1"/></geometry></collision>',
        '<collision><origin xyz="0 0 0.02"/><geometry><mesh filename="belly.stl" scale="1 1.5 1"/>'
        '</geometry></collision>')
    urdf = tmp_path / "mesh_bot.urdf"
    urdf.write_text(text)
    m = load_rover(urdf)
    shapes = [s for s in read_shapes(str(urdf), m.pin_model, {w.name for w in m.wheels})
              if s.link == "chassis"]
    assert len(shapes) == 1 and shapes[0].kind == "box" and "belly.stl" in shapes[0].source
    np.testing.assert_allclose(shapes[0].size, (0.2, 0.15, 0.05), atol=1e-12)
    np.testing.assert_allclose(shapes[0].p, (0.0, 0.0, 0.02), atol=1e-12)


def test_high_centring_scenario_stops_the_rover_with_the_belly_in_the_trace(tmp_path):
    out = tmp_path / "hc.npz"
    res = subprocess.run([sys.executable, "-m", "rover_sim", "run",
                          str(ROOT / "scenarios" / "four_wheel_high_centre.toml"), "-o", str(out),
                          "--set", "sim.duration=6.0"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "warning: body 'chassis' touched the ground" in res.stderr
    assert "high-centred" in res.stderr
    from rover_sim.trace import read_trace
    tr = read_trace(str(out))
    assert list(tr["body_names"]) == ["chassis"]
    t, on = tr["time"], tr["body_in_contact"][:, 0]
    late = t > 5.0
    assert not on[t < 3.0].any() and on[late].all()
    wheel_load = tr["wheel_force"][late][:, :, 2].sum(axis=1)
    assert wheel_load.mean() < 0.05 * 26.0 * G and wheel_load[-1] == 0.0   # the wheels in the air
    assert np.linalg.norm(tr["body_force"][late][-1]) == pytest.approx(26.0 * G, rel=0.05)
    x = tr["base_position"][:, 0]
    assert np.ptp(x[late]) < 1e-3 and 1.0 < x[-1] < 1.55             # stopped on the ridge
    assert np.all(np.abs(tr["v"][late][:, 6:]) > 3.5)                 # wheels still spinning


def test_a_dragging_arm_drags_with_mu_and_balances_its_moment():
    """A passive arm trailing on the ground behind a driving robot (arm_bot.urdf): in steady
    sliding its contact force lies on the friction cone against the motion, |F_x| = μ F_z, and the
    moments about the arm's pivot balance (the arm is not accelerating): r_C × F + r_G × m g = 0
    about the joint axis, computed here from Pinocchio's placements."""
    m = load_rover(ROBOTS / "arm_bot.urdf")
    cmd = [JointCommand("speed", ("left_wheel_joint", "right_wheel_joint"),
                        Schedule((0.0, 1.0), (0.0, 3.0)), gain=20.0, limit=10.0)]
    sim = Simulator(m, Flat(), make_law("visco_elastic"), cmd, h=H, gravity=G)
    d = sim.create_data()
    q = m.neutral()
    q[2] = 0.1
    q[m.iq("arm_joint")] = 1.0                      # raised: it falls onto the ground and trails
    d.reset(q, np.zeros(m.nv))
    for _ in range(2500):
        q_step = d.q.copy()
        sim.advance(d)
    b = sim.extras.body_names.index("arm")
    inc, F = sim.extras.body_state(d.xw)
    assert inc[b] and d.v[0] > 0.25
    assert F[b, 0] < 0.0 and -F[b, 0] == pytest.approx(MU * F[b, 2], rel=1e-9)
    _, depth, pts, fr, frc, _, _, _ = sim.extras.workspace(d.xw)
    pm = m.pin_model
    pdat = pm.createData()
    pin.forwardKinematics(pm, pdat, q_step)
    jid = pm.getJointId("arm_joint")
    oMj = pdat.oMi[jid]
    axis = oMj.rotation[:, 1]
    com = oMj.act(pm.inertias[jid].lever)
    tau = np.cross(com - oMj.translation, [0.0, 0.0, -pm.inertias[jid].mass * G]) @ axis
    for i in np.flatnonzero((depth > 0) & (sim.extras.point_body == b)):
        tau += np.cross(pts[i] - oMj.translation, fr[i] @ frc[i]) @ axis
    assert abs(tau) <= 1e-6 * pm.inertias[jid].mass * G * 0.12


def test_a_body_below_the_wheels_starts_on_the_surface_not_buried(tmp_path):
    """The caster sphere made 2 cm lower than the wheels: the scenario's initial state is raised
    so that it touches instead of starting 2 cm deep (its spring would launch the robot)."""
    from rover_sim.body_contact import deepest_point
    from rover_sim.scenario import build, load_scenario
    urdf = tmp_path / "low_caster.urdf"
    urdf.write_text((ROBOTS / "caster_bot.urdf").read_text().replace(
        '<origin xyz="-0.15 0 -0.05"/>', '<origin xyz="-0.15 0 -0.07"/>'))
    scn = tmp_path / "s.toml"
    scn.write_text(f'name = "low"\n[model]\nurdf = "{urdf}"\n[terrain]\nkind = "flat"\n'
                   '[contact]\nlaw = "visco_elastic"\n[sim]\ndt = 0.001\nduration = 0.5\n')
    r = build(load_scenario(scn))
    assert deepest_point(r.sim, r.q0) == pytest.approx(0.0, abs=1e-12)
    assert r.q0[2] == pytest.approx(0.1 + 0.02, abs=1e-9)
    d = r.sim.create_data()
    d.reset(r.q0, r.v0)
    for _ in range(500):
        r.sim.advance(d)
        assert abs(d.v[2]) < 0.5                  # dropped onto its wheels, never launched


def _rolling_error(urdf, ratio, h, th):
    """Relative error of the mean speed down the slope over [0.25, 0.5] s against a = ratio g sin θ
    from rest, and the last step's contact forces."""
    m = load_rover(ROBOTS / urdf)
    sim = Simulator(m, Slope(angle=th), make_law("visco_elastic"), h=h, gravity=G)
    d = sim.create_data()
    q = m.neutral()
    q[:3] = 0.1 * np.array([-math.sin(th), 0.0, math.cos(th)])     # resting on the slope
    d.reset(q, np.zeros(m.nv))
    n1, n2 = int(round(0.25 / h)), int(round(0.5 / h))
    x = {}
    for k in range(1, n2 + 1):
        sim.advance(d)
        if k in (n1, n2):
            x[k] = d.q[:3].copy()
    down = np.array([-math.cos(th), 0.0, -math.sin(th)])
    v_mid = (x[n2] - x[n1]) @ down / 0.25
    _, depth, _, _, frc, _, _, _ = sim.extras.workspace(d.xw)
    return v_mid / (ratio * G * math.sin(th) * 0.375) - 1.0, frc[depth > 0]


@pytest.mark.parametrize("urdf,ratio", [("ball.urdf", 5.0 / 7.0), ("roller.urdf", 2.0 / 3.0)])
def test_a_ball_and_a_cylinder_roll_down_a_slope_at_the_closed_form_rate(urdf, ratio):
    """Rolling without slipping (μ = 0.6 ≥ (1 − ratio)/ratio · tan θ at 15°): a = ratio g sin θ,
    5/7 for a solid ball, 2/3 for a solid cylinder; the contact force stays inside the cone.  The
    step is first order: the error halves with h (measured 3.4e-3 and 1.8e-3 for the ball at 1
    and 0.5 ms: the free-flyer's SE(3) update moves a fast-spinning body's centre off the
    tangent by ~v ω h²/2 per step, which the stiff normal spring gives back)."""
    th = math.radians(15.0)
    e1, F = _rolling_error(urdf, ratio, 1e-3, th)
    e2, _ = _rolling_error(urdf, ratio, 5e-4, th)
    assert abs(e1) < TOL["rolling_rel"]
    assert abs(e2) == pytest.approx(abs(e1) / 2, rel=0.15)         # first order in h
    assert len(F) and np.all(np.hypot(F[:, 0], F[:, 1]) < MU * F[:, 2])   # rolling, not sliding


def test_an_upright_cylinder_stands_on_its_end_disc():
    """The same cylinder standing on an end disc rests at its half length (its 4 rim points of
    the lower disc carry it, the support direction fixed when the disc lies flat)."""
    m = load_rover(ROBOTS / "roller.urdf")
    sim = Simulator(m, Flat(), make_law("visco_elastic"), h=H, gravity=G)
    d = sim.create_data()
    q = m.neutral()
    q[2] = 0.16
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(math.pi / 2, 0.0, 0.0)).coeffs()   # axis vertical
    d.reset(q, np.zeros(m.nv))
    for _ in range(1000):
        sim.advance(d)
    k_n = BodyContactParams().k_n
    assert d.q[2] == pytest.approx(0.15 - m.total_mass * G / (4 * k_n), abs=1e-7)
    assert np.max(np.abs(d.v)) < 1e-9
