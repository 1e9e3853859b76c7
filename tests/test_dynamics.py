"""Issue 2: the model layer and the semi-implicit integrator against things that are not themselves.

Oracles: Pinocchio's own generalized gravity, the closed-form discrete solution of semi-implicit
Euler for free fall, energy conservation (and its first-order convergence in h), a kinematic
coupling, and a hand calculation from the URDF's masses for the test bed's multipliers.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from contact_laws import make_law
from rover_sim.integrator import JointCommand, Schedule, Simulator
from rover_sim.model import ModelError, load_rover, total_energy
from rover_sim.simulate import simulate
from rover_sim.terrain import Flat

from .conftest import URDF

TOL = {
    "M_sym": 1e-12,          # relative, M − Mᵀ
    "gravity": 1e-10,        # N·m, c(q, 0) vs generalized gravity
    "free_fall_discrete": 1e-9,  # m
    "energy_rel": 0.01,      # over 10 s at h = 1 ms
    "mimic": 1e-8,           # rad
    "testbed_velocity": 1e-9,  # m/s, rad/s
    "testbed_force": 1e-6,   # relative to the hand calculation
}


def random_q(model, rng):
    q = model.neutral()
    pm = model.pin_model
    for jid in range(1, pm.njoints):
        j = pm.joints[jid]
        sl = slice(j.idx_q, j.idx_q + j.nq)
        if j.nq == 7:   # free flyer
            q[sl] = pin.SE3ToXYZQUAT(pin.SE3.Random())
        elif j.nq == 2:  # continuous: (cos, sin)
            a = rng.uniform(-math.pi, math.pi)
            q[sl] = [math.cos(a), math.sin(a)]
        else:
            q[sl] = rng.uniform(-0.5, 0.5, j.nq)
    return q


@pytest.mark.parametrize("name", sorted(URDF))
def test_mass_matrix_spd_and_gravity(name):
    model = load_rover(URDF[name])
    data = model.create_data()
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = random_q(model, rng)
        M, c = data.compute(q, np.zeros(model.nv))
        assert np.max(np.abs(M - M.T)) <= TOL["M_sym"] * np.max(np.abs(M))
        assert np.min(np.linalg.eigvalsh(M)) > 0.0
        g = pin.computeGeneralizedGravity(model.pin_model, model.pin_model.createData(), q)
        assert np.max(np.abs(c - g)) < TOL["gravity"]


def free_fall(name, h=1e-3, T=1.0):
    model = load_rover(URDF[name])
    sim = Simulator(model, Flat(-1e3), make_law("null"), h=h, gravity=9.81)
    q0 = model.neutral()
    tr = simulate(sim, q0, np.zeros(model.nv), T, record_every=1)
    return tr


@pytest.mark.parametrize("name", ["rocker_bogie", "four_wheel"])
def test_free_fall_is_exact_discrete_semi_implicit_euler(name):
    h, g = 1e-3, 9.81
    tr = free_fall(name, h)
    k = np.arange(len(tr["time"]))
    z_exact = -g * h * h * k * (k + 1) / 2  # v_k = −g h k; z_k = h Σ_{i=1..k} v_i
    z = tr["q"][:, 2]
    assert np.max(np.abs(z - z_exact)) < TOL["free_fall_discrete"]
    t = tr["time"]
    assert np.all(np.abs(z - (-g * t * t / 2)) <= g * h * t / 2 + 1e-12)
    assert np.max(np.abs(tr["q"][:, :2])) < 1e-12  # no horizontal drift


def tumbling_energy_error(h, T=10.0, seed=3):
    model = load_rover(URDF["rocker_bogie"])
    # gravity 0: a rover tumbling in free space.  (Under gravity the semi-implicit Euler energy
    # drifts by exactly −½ m g² h t, the free-fall test above already pins that solution down.)
    # joints free: the URDF's stops (issue 16) would take energy out of the tumbling joints
    sim = Simulator(model, Flat(-1e4), make_law("null"), h=h, gravity=0.0,
                    joint_modes={j: "free" for j in model.joint_index})
    rng = np.random.default_rng(seed)
    q0 = model.neutral()
    v0 = rng.normal(0.0, 0.5, model.nv)
    v0[model.iv("right_rocker_joint")] = -v0[model.iv("left_rocker_joint")]  # consistent with A
    tr = simulate(sim, q0, v0, T, record_every=50)
    data = sim.model.create_data()  # the simulator's own model carries its gravity (0 here)
    E = np.array([total_energy(sim.model, data, q, v) for q, v in zip(tr["q"], tr["v"])])
    return np.max(np.abs(E - E[0])) / abs(E[0]), tr


def test_energy_kept_without_contact_and_first_order_in_h():
    err1, tr = tumbling_energy_error(1e-3)
    err2, _ = tumbling_energy_error(5e-4)
    assert err1 < TOL["energy_rel"]
    assert err2 <= 0.5 * err1 * 1.05
    # and the differential holds throughout
    model = load_rover(URDF["rocker_bogie"])
    ql, qr = model.iq("left_rocker_joint"), model.iq("right_rocker_joint")
    assert np.max(np.abs(tr["q"][:, ql] + tr["q"][:, qr])) < TOL["mimic"]


def test_differential_holds_under_random_torques():
    model = load_rover(URDF["rocker_bogie"])
    rng = np.random.default_rng(7)
    times = tuple(np.linspace(0, 10, 41))
    cmds = [JointCommand("torque", (j,), Schedule(times, tuple(rng.normal(0, 5, 41))))
            for j in model.joint_index if j != "root_joint"]
    sim = Simulator(model, Flat(-1e4), make_law("null"), cmds, h=1e-3)
    tr = simulate(sim, model.neutral(), np.zeros(model.nv), 10.0, record_every=10)
    ql, qr = model.iq("left_rocker_joint"), model.iq("right_rocker_joint")
    dev = np.abs(tr["q"][:, ql] + tr["q"][:, qr])
    assert np.max(np.abs(tr["q"][:, ql])) > 0.01  # the rockers did move
    assert np.max(dev) < TOL["mimic"]


def _urdf_mass(path, link):
    root = ET.parse(path).getroot()
    ln = [x for x in root.findall("link") if x.get("name") == link][0]
    inertial = ln.find("inertial")
    I = inertial.find("inertia")
    return float(inertial.find("mass").get("value")), float(I.get("iyy"))


def test_testbed_prescribed_motion_multipliers_match_hand_calculation():
    path = URDF["single_wheel_testbed"]
    model = load_rover(path)
    assert not model.floating
    a, alpha = 0.4, 3.0   # m/s², rad/s²: carriage and wheel-spin ramps
    T = 1.0
    cmds = [JointCommand("velocity", ("carriage_joint",), Schedule((0.0, T), (0.0, a * T))),
            JointCommand("velocity", ("wheel_joint",), Schedule((0.0, T), (0.0, alpha * T)))]
    # the slider free of its URDF stops (issue 16): it falls 1.2 m in 0.5 s, past its −0.3 m limit
    sim = Simulator(model, Flat(-1e3), make_law("null"), cmds, h=1e-3,
                    joint_modes={"vertical_joint": "free"})
    tr = simulate(sim, model.neutral(), np.zeros(model.nv), 0.5, record_every=1)
    t = tr["time"]
    v = tr["v"]
    ic, iw, iz = model.iv("carriage_joint"), model.iv("wheel_joint"), model.iv("vertical_joint")
    # velocities at the end of each step meet the targets
    assert np.max(np.abs(v[1:, ic] - a * t[1:])) < TOL["testbed_velocity"]
    assert np.max(np.abs(v[1:, iw] - alpha * t[1:])) < TOL["testbed_velocity"]
    # the vertical joint is free: it falls at g
    assert abs(v[-1, iz] - (-9.81 * t[-1])) < 1e-9
    m_c, _ = _urdf_mass(path, "carriage")
    m_s, _ = _urdf_mass(path, "slider")
    m_w, Iyy_w = _urdf_mass(path, "wheel")
    F_expected = (m_c + m_s + m_w) * a
    tau_expected = Iyy_w * alpha
    names = tr.row_names
    F = tr["row_force"][5:, names.index("velocity:carriage_joint")]
    tau = tr["row_force"][5:, names.index("velocity:wheel_joint")]
    assert np.max(np.abs(F / F_expected - 1)) < TOL["testbed_force"]
    assert np.max(np.abs(tau / tau_expected - 1)) < TOL["testbed_force"]


def test_bad_urdf_inputs(tmp_path):
    with pytest.raises(ModelError, match="nothere.urdf.*not found"):
        load_rover(tmp_path / "nothere.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ModelError, match="bad.urdf"):
        load_rover(bad)
    nowheel = tmp_path / "nowheel.urdf"
    nowheel.write_text("""<robot name="x"><link name="a"><inertial><mass value="1"/>
      <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>""")
    with pytest.raises(ModelError, match="nowheel.urdf: wheels") as exc:
        load_rover(nowheel)
    assert "\n" not in str(exc.value)  # one line
