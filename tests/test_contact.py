"""Issue 3: contact frames, A_w, u_c, sinkage and slip, against independent computations.

A_w is checked against central finite differences of the wheel's material point (Pinocchio's
forward kinematics along ``pin.integrate``), and A_wᵀ against Pinocchio's own frame Jacobian of a
frame placed at C; sinkage against the geometric depth of a wheel placed by hand.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from rover_sim.contact import WheelContact
from rover_sim.model import load_rover
from rover_sim.terrain import Flat, HeightMap, Rough, Slope, TerrainError

from .conftest import URDF
from .test_dynamics import random_q

TOL = {
    "fd_rel": 1e-6,       # A_w v vs central differences, relative to ‖v_C‖ + r‖ω‖
    "sinkage": 1e-9,      # m
    "frame": 1e-12,       # orthonormality
    "wrench": 1e-10,      # N, N·m
    "slip_reg": 1e-4,     # standstill regularisation: relative error (ε/D)², ε = 1 mm/s, D = 0.3 m/s
}

EPS_FD = 1e-6


def terrains():
    xs = np.linspace(-5, 5, 41)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    wavy = 0.05 * np.sin(1.3 * X) * np.cos(0.7 * Y)
    return {
        "flat": Flat(0.1),
        "slope": Slope(math.radians(15), math.radians(30), 0.05),
        "rough": Rough(rms=0.03, seed=4),
        "heightmap": HeightMap(wavy, spacing=0.25, origin=(-5, -5)),
    }


def material_point_velocity_fd(model, q, v, jid, J_p):
    """Central-difference world velocity and angular velocity of a point fixed in joint jid."""
    pm = model.pin_model
    d = pm.createData()
    out = []
    for s in (+1, -1):
        qs = pin.integrate(pm, q, s * EPS_FD * v)
        pin.forwardKinematics(pm, d, qs)
        out.append(d.oMi[jid].copy())
    p_plus = out[0].act(J_p)
    p_minus = out[1].act(J_p)
    w = pin.log3(out[0].rotation @ out[1].rotation.T) / (2 * EPS_FD)
    return (p_plus - p_minus) / (2 * EPS_FD), w


@pytest.mark.parametrize("terrain_name", ["flat", "slope", "rough", "heightmap"])
@pytest.mark.parametrize("name", sorted(URDF))
def test_A_w_matches_finite_difference_of_material_point(name, terrain_name):
    model = load_rover(URDF[name])
    terrain = terrains()[terrain_name]
    wc = WheelContact(model, terrain)
    data = model.create_data()
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = random_q(model, rng)
        v = rng.normal(0, 1.0, model.nv)
        data.compute(q, v)
        cs = wc.compute(data, v)
        for i, w in enumerate(model.wheels):
            oMi = data.pin_data.oMi[w.joint_id]
            J_p = oMi.actInv(cs.W_p_C[i])  # C as a point fixed in the wheel body
            v_fd, w_fd = material_point_velocity_fd(model, q, v, w.joint_id, J_p)
            R = cs.W_R_C[i]
            v_an = R @ cs.u_c[i, :3]
            w_an = R @ cs.u_c[i, 3:]
            scale = np.linalg.norm(v_fd) + w.radius * np.linalg.norm(w_fd) + 1e-12
            assert np.linalg.norm(v_an - v_fd) / scale < TOL["fd_rel"]
            assert np.linalg.norm(w_an - w_fd) * w.radius / scale < TOL["fd_rel"]
            assert np.allclose(cs.A_w[6 * i:6 * i + 6] @ v, cs.u_c[i])


@pytest.mark.parametrize("name", sorted(URDF))
def test_contact_frame_right_handed_and_t_is_rolling_direction(name):
    model = load_rover(URDF[name])
    wc = WheelContact(model, terrains()["slope"])
    data = model.create_data()
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = random_q(model, rng)
        for i, w in enumerate(model.wheels):
            v = np.zeros(model.nv)
            v[w.iv] = 1.0  # positive spin of this wheel alone
            data.compute(q, v)
            cs = wc.compute(data, v)
            R = cs.W_R_C[i]
            assert np.allclose(R.T @ R, np.eye(3), atol=TOL["frame"])
            assert abs(np.linalg.det(R) - 1.0) < TOL["frame"]
            # the rim point at C moves backwards (−t) under positive spin: the wheel rolls along +t
            assert cs.u_c[i, 0] < 0.0
            # the projection of the spin axis on the ground plane is l
            a = model.wheel_centres(q)[1][i]   # Pinocchio's forward kinematics
            n = R[:, 2]
            a_proj = a - (a @ n) * n
            assert np.allclose(R[:, 1], a_proj / np.linalg.norm(a_proj), atol=1e-12)


def make_testbed_state(v_carriage, omega, depth=0.0, terrain=None):
    model = load_rover(URDF["single_wheel_testbed"])
    wc = WheelContact(model, terrain or Flat())
    data = model.create_data()
    q = model.neutral()
    q[model.iq("vertical_joint")] = -depth
    v = np.zeros(model.nv)
    v[model.iv("carriage_joint")] = v_carriage
    v[model.iv("wheel_joint")] = omega
    data.compute(q, v)
    return model, wc.compute(data, v)


def test_slip_conventions_on_the_testbed():
    r = 0.15
    _, cs = make_testbed_state(0.3, 0.3 / r, depth=0.01)
    assert np.allclose(cs.u_c[0, :3], 0.0, atol=1e-15)
    assert abs(cs.slip[0]) < 1e-12 and cs.in_contact[0]
    _, cs = make_testbed_state(0.3, 0.0, depth=0.01)      # locked wheel dragged forwards
    assert cs.slip[0] == pytest.approx(-1.0, abs=TOL["slip_reg"])
    _, cs = make_testbed_state(-0.3, 0.0, depth=0.01)     # ... and backwards
    assert cs.slip[0] == pytest.approx(-1.0, abs=TOL["slip_reg"])
    _, cs = make_testbed_state(0.0, 2.0, depth=0.01)      # spinning in place
    assert cs.slip[0] == pytest.approx(1.0, abs=TOL["slip_reg"])
    _, cs = make_testbed_state(0.2, 0.2 / (r * 0.7), depth=0.01)  # driving at 30 % slip
    assert cs.slip[0] == pytest.approx(0.3, abs=1e-4)
    _, cs = make_testbed_state(0.2, 0.7 * 0.2 / r, depth=0.01)    # skidding: s = (rω − v)/v = −0.3
    assert cs.slip[0] == pytest.approx(-0.3, abs=1e-4)
    # regularised at standstill: continuous, tends to 0
    s_small = [make_testbed_state(0.0, w, 0.01)[1].slip[0] for w in (1e-6, 1e-5, 1e-4)]
    assert all(abs(s) < 0.1 for s in s_small) and abs(s_small[0]) < abs(s_small[2])


def test_slip_angle():
    model = load_rover(URDF["four_wheel"])
    wc = WheelContact(model, Flat(-10))
    data = model.create_data()
    q = model.neutral()
    v = np.zeros(model.nv)
    v[0], v[1] = 1.0, math.tan(0.3)  # base moves at 0.3 rad to the left of its heading
    data.compute(q, v)
    cs = wc.compute(data, v)
    assert np.allclose(cs.slip_angle, 0.3, atol=1e-5)


@pytest.mark.parametrize("terrain_name", ["flat", "slope", "heightmap_plane"])
def test_sinkage_of_a_wheel_placed_at_known_depth(terrain_name):
    angle = math.radians(12)
    if terrain_name == "flat":
        terrain = Flat(0.2)
    elif terrain_name == "slope":
        terrain = Slope(angle, 0.0, 0.2)
    else:  # a grid sampled from the same plane: the bicubic spline reproduces it exactly
        xs = np.linspace(-2, 2, 17)
        X, Y = np.meshgrid(xs, xs, indexing="ij")
        terrain = HeightMap(0.2 + math.tan(angle) * X, spacing=0.25, origin=(-2, -2))
    model = load_rover(URDF["single_wheel_testbed"])
    wc = WheelContact(model, terrain)
    data = model.create_data()
    r = model.wheels[0].radius
    for depth in (0.0123, 0.05, -0.02):
        for x in (-0.7, 0.0, 0.9):
            q = model.neutral()
            q[model.iq("carriage_joint")] = x
            n = terrain.normal(np.array([x]), np.array([0.0]))[0]
            H = float(terrain.height(np.array([x]), np.array([0.0]))[0])
            # centre at distance (r − depth) from the plane along its normal, straight above (x, 0)
            z_O = H + (r - depth) / n[2]
            q[model.iq("vertical_joint")] = z_O - r
            data.compute(q, np.zeros(model.nv))
            cs = wc.compute(data, np.zeros(model.nv))
            assert abs(cs.depth[0] - depth) < TOL["sinkage"]
            assert abs(cs.z[0] - max(depth, 0.0)) < TOL["sinkage"]
            assert cs.in_contact[0] == (depth > 0)


@pytest.mark.parametrize("name", sorted(URDF))
def test_wrench_maps_like_pinocchio_frame_jacobian(name):
    model = load_rover(URDF[name])
    terrain = terrains()["slope"]
    wc = WheelContact(model, terrain)
    data = model.create_data()
    rng = np.random.default_rng(5)
    q = random_q(model, rng)
    data.compute(q, np.zeros(model.nv))
    cs = wc.compute(data, np.zeros(model.nv))
    lam = rng.normal(0, 100, (model.nw, 6))
    tau_ours = cs.A_w.T @ lam.ravel()
    # independent: Pinocchio frames placed at each C, world-aligned frame Jacobians
    pm = pin.Model(model.pin_model)
    fids = []
    for i, w in enumerate(model.wheels):
        oMi = data.pin_data.oMi[w.joint_id]
        placement = oMi.actInv(pin.SE3(np.eye(3), cs.W_p_C[i]))
        fids.append(pm.addFrame(pin.Frame(f"C{i}", w.joint_id, placement, pin.FrameType.OP_FRAME)))
    d2 = pm.createData()
    pin.computeJointJacobians(pm, d2, q)
    pin.updateFramePlacements(pm, d2)
    tau_pin = np.zeros(model.nv)
    for i, fid in enumerate(fids):
        J = pin.getFrameJacobian(pm, d2, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        R = cs.W_R_C[i]
        tau_pin += J[:3].T @ (R @ lam[i, :3]) + J[3:].T @ (R @ lam[i, 3:])
    assert np.max(np.abs(tau_ours - tau_pin)) < TOL["wrench"] * np.max(np.abs(tau_pin))


def test_pure_axle_moment_is_the_wheel_joint_torque():
    model, cs = make_testbed_state(0.0, 0.0, depth=0.01)
    lam = np.zeros((1, 6))
    lam[0, 4] = 7.5  # N·m about l = axle
    tau = cs.A_w.T @ lam.ravel()
    assert tau[model.iv("wheel_joint")] == pytest.approx(7.5, rel=1e-14)
    # and a pure F_t at C gives the wheel joint −r F_t (the moment of the force about the axle)
    lam = np.zeros((1, 6))
    lam[0, 0] = 10.0
    tau = cs.A_w.T @ lam.ravel()
    assert tau[model.iv("wheel_joint")] == pytest.approx(-0.15 * 10.0, rel=1e-12)
    assert tau[model.iv("carriage_joint")] == pytest.approx(10.0, rel=1e-12)


def test_wheel_off_the_ground_is_finite_and_not_in_contact():
    model, cs = make_testbed_state(0.3, 1.0, depth=-0.5)
    assert cs.z[0] == 0.0 and not cs.in_contact[0]
    for f in ("u_c", "A_w", "slip", "slip_angle", "W_R_C"):
        assert np.all(np.isfinite(getattr(cs, f)))


def test_heightmap_bad_input(tmp_path):
    with pytest.raises(TerrainError, match="missing.npy"):
        HeightMap.from_file(str(tmp_path / "missing.npy"), 0.1)
    p = tmp_path / "nan.npy"
    Z = np.zeros((10, 10))
    Z[3, 3] = np.nan
    np.save(p, Z)
    with pytest.raises(TerrainError, match="nan.npy.*NaN"):
        HeightMap.from_file(str(p), 0.1)
    p = tmp_path / "flat1d.npy"
    np.save(p, np.zeros(10))
    with pytest.raises(TerrainError, match="flat1d.npy.*2-D"):
        HeightMap.from_file(str(p), 0.1)
    p = tmp_path / "junk.npy"
    p.write_text("not numpy")
    with pytest.raises(TerrainError, match="junk.npy"):
        HeightMap.from_file(str(p), 0.1)


def test_heightmap_png_and_normals_consistent(tmp_path):
    import matplotlib.image as mpimg

    img = np.tile(np.linspace(0, 1, 32), (32, 1))  # brightness rises along +x (columns)
    p = tmp_path / "ramp.png"
    mpimg.imsave(p, img, cmap="gray", vmin=0, vmax=1)
    hm = HeightMap.from_file(str(p), spacing=0.1, height_scale=0.5)
    x = np.array([1.0, 2.0])
    y = np.array([1.5, 1.5])
    assert np.all(np.diff(hm.height(np.linspace(0.5, 2.5, 5), np.full(5, 1.5))) > 0)
    # normals are the gradient of the same interpolant: compare with finite differences
    e = 1e-6
    Hx = (hm.height(x + e, y) - hm.height(x - e, y)) / (2 * e)
    Hy = (hm.height(x, y + e) - hm.height(x, y - e)) / (2 * e)
    n_fd = np.stack([-Hx, -Hy, np.ones(2)], 1)
    n_fd /= np.linalg.norm(n_fd, axis=1, keepdims=True)
    assert np.allclose(hm.normal(x, y), n_fd, atol=1e-6)
