"""Wheel discovery on real robot files (rover_sim.model): mesh and cylinder tyres, the largest
tyre, the alignment tolerance with its warnings and rejections, explicit wheels, forward
direction, sides and command signs.

The oracles are the generator's own numbers (tests/robots/make_robots.py), rotation matrices
written out independently of the URDF's roll–pitch–yaw, and the geometry of rolling: a wheel
whose positive spin rolls it along ``a × e_z``.
"""
from __future__ import annotations

import math
import pathlib
import sys

import numpy as np
import pytest

from rover_sim.model import ALIGN_TOL, ModelError, load_rover

ROBOTS = pathlib.Path(__file__).parent / "robots"
sys.path.insert(0, str(ROBOTS))
import make_robots as gen  # noqa: E402

SIX = ROBOTS / "sixwheel_description" / "urdf" / "sixwheel.urdf"
SIX_XACRO = ROBOTS / "sixwheel_description" / "urdf" / "sixwheel.urdf.xacro"
MIRROR = ROBOTS / "mirror4.urdf"

TOL = {
    "mesh_radius": 1e-6,   # m: the STL stores float32 vertices on the generator's radius
    "mesh_width": 1e-6,    # m
    "centre": 1e-9,        # m: the tyre centre on the joint axis
}

INERTIAL = ('<inertial><mass value="{m}"/><inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="0" '
            'ixz="0" iyz="0"/></inertial>')


def one_wheel(collisions: str, axis: str = "0 1 0", joint: str = "continuous",
              wheel_inertial: bool = True, extra: str = "") -> str:
    """A chassis and one wheel link carrying ``collisions`` on a joint along ``axis``."""
    wi = INERTIAL.format(m=1.0, i=0.01) if wheel_inertial else ""
    lim = '<limit lower="-1" upper="1" effort="1" velocity="1"/>' if joint == "revolute" else ""
    return (f'<robot name="t"><link name="base">{INERTIAL.format(m=10.0, i=1.0)}</link>'
            f'<link name="wheel">{wi}{collisions}</link>'
            f'<joint name="wheel_joint" type="{joint}"><parent link="base"/><child link="wheel"/>'
            f'<origin xyz="0 0.3 -0.1"/><axis xyz="{axis}"/>{lim}</joint>{extra}</robot>')


def cyl(r: float, b: float, rpy: str = "1.5707963267948966 0 0", xyz: str = "0 0 0") -> str:
    return (f'<collision><origin xyz="{xyz}" rpy="{rpy}"/><geometry><cylinder radius="{r}" '
            f'length="{b}"/></geometry></collision>')


def write(tmp_path, text: str, name: str = "t.urdf") -> pathlib.Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# ------------------------------------------------------------------------------- mesh tyres
def test_six_mesh_wheels_found_with_the_generator_radius():
    m = load_rover(SIX)
    assert [w.name for w in m.wheels] == [f"{n}_wheel" for n in gen.WHEELS]
    for w in m.wheels:
        assert w.source == "mesh wheel.stl"
        assert abs(w.radius - gen.WHEEL_R) < TOL["mesh_radius"]
        assert abs(w.width - gen.WHEEL_B) < TOL["mesh_width"]
        assert np.linalg.norm(w.J_p_O) < TOL["centre"]
        np.testing.assert_allclose(w.J_axis, [0.0, 1.0, 0.0])
    assert m.warnings == ()
    # the pivots carry the URDF limits the joint-limit helper enforces
    assert m.limits == {f"{c}_pivot": (-gen.STEER_LIMIT, gen.STEER_LIMIT)
                        for c in ("front_left", "rear_left", "front_right", "rear_right")}


def test_xacro_gives_the_same_wheels_and_dynamics():
    a, b = load_rover(SIX), load_rover(SIX_XACRO)
    assert [(w.name, w.joint, w.radius, w.width, w.side, w.sign) for w in a.wheels] == \
           [(w.name, w.joint, w.radius, w.width, w.side, w.sign) for w in b.wheels]
    assert a.total_mass == b.total_mass == pytest.approx(
        gen.CHASSIS_M + 6 * gen.WHEEL_M + 4 * gen.STEER_M, rel=1e-12)
    import pinocchio as pin

    q = pin.randomConfiguration(a.pin_model, -np.ones(a.nq), np.ones(a.nq))
    da, db = a.pin_model.createData(), b.pin_model.createData()
    np.testing.assert_array_equal(pin.crba(a.pin_model, da, q), pin.crba(b.pin_model, db, q))
    assert a.limits == b.limits


def test_mesh_radius_about_the_joint_axis_not_the_mesh_axis(tmp_path):
    """A scaled mesh: r and b from the vertices after the URDF scale, about the joint axis."""
    stl = ROBOTS / "sixwheel_description" / "meshes" / "wheel.stl"
    col = (f'<collision><origin rpy="1.5707963267948966 0 0"/><geometry><mesh filename="{stl}" '
           'scale="2 2 0.5"/></geometry></collision>')
    m = load_rover(write(tmp_path, one_wheel(col)))
    w = m.wheels[0]
    assert abs(w.radius - 2 * gen.WHEEL_R) < 2 * TOL["mesh_radius"]
    assert abs(w.width - 0.5 * gen.WHEEL_B) < TOL["mesh_width"]


def test_a_mesh_that_is_not_round_about_the_axis_is_rejected_with_a_line(tmp_path):
    stl = ROBOTS / "sixwheel_description" / "meshes" / "wheel.stl"
    # the tyre's axis along the link's x while the joint turns about y: a disc seen edge-on
    col = (f'<collision><origin rpy="0 1.5707963267948966 0"/><geometry><mesh filename="{stl}"/>'
           '</geometry></collision>')
    p = write(tmp_path, one_wheel(col + cyl(0.05, 0.02)))
    m = load_rover(p)  # the small aligned cylinder is the tyre; the mesh is said to be rejected
    assert m.wheels[0].radius == 0.05
    assert any("off the joint axis" in w or "not round" in w or "revolution" in w
               for w in m.warnings), m.warnings
    with pytest.raises(ModelError, match="wheels: no wheel found.*mesh 'wheel.stl'"):
        load_rover(write(tmp_path, one_wheel(col), "only_mesh.urdf"))


@pytest.mark.parametrize("delta", [2e-6, 5e-4, 1.5e-3])
def test_near_miss_mesh_measured_about_the_joint_axis(tmp_path, delta):
    """A tyre mesh tilted by δ: its axis estimated from the hull's inertia, and its extent about
    the joint axis that of a tilted disc, r' = r cos δ + (b/2) sin δ, b' = b cos δ + 2 r sin δ."""
    stl = ROBOTS / "sixwheel_description" / "meshes" / "wheel.stl"
    col = (f'<collision><origin rpy="{math.pi / 2 + delta!r} 0 0"/><geometry><mesh '
           f'filename="{stl}"/></geometry></collision>')
    m = load_rover(write(tmp_path, one_wheel(col)))
    w = m.wheels[0]
    r, b = gen.WHEEL_R, gen.WHEEL_B
    assert abs(w.radius - (r * math.cos(delta) + 0.5 * b * math.sin(delta))) < TOL["mesh_radius"]
    assert abs(w.width - (b * math.cos(delta) + 2 * r * math.sin(delta))) < TOL["mesh_width"]
    line = [x for x in m.warnings if "taken as aligned" in x]
    assert len(line) == 1
    assert float(line[0].split("axis ")[1].split(" rad")[0]) == pytest.approx(delta, rel=1e-2)


@pytest.mark.parametrize("delta", [3e-3, 0.1])
def test_misaligned_mesh_rejected_with_a_line(tmp_path, delta):
    stl = ROBOTS / "sixwheel_description" / "meshes" / "wheel.stl"
    col = (f'<collision><origin rpy="{math.pi / 2 + delta!r} 0 0"/><geometry><mesh '
           f'filename="{stl}"/></geometry></collision>')
    with pytest.raises(ModelError, match=f"axis of symmetry is {delta:.3g} rad off the joint axis"):
        load_rover(write(tmp_path, one_wheel(col)))


def test_an_eccentric_mesh_is_not_a_tyre(tmp_path):
    stl = ROBOTS / "sixwheel_description" / "meshes" / "wheel.stl"
    col = (f'<collision><origin xyz="0.02 0 0" rpy="1.5707963267948966 0 0"/><geometry>'
           f'<mesh filename="{stl}"/></geometry></collision>')
    with pytest.raises(ModelError, match="not round about the joint axis"):
        load_rover(write(tmp_path, one_wheel(col)))


def test_an_unresolved_mesh_is_named(tmp_path):
    col = ('<collision><geometry><mesh filename="package://nowhere_pkg/meshes/w.stl"/></geometry>'
           '</collision>')
    with pytest.raises(ModelError, match=r"package://nowhere_pkg/meshes/w.stl.*does not resolve"):
        load_rover(write(tmp_path, one_wheel(col)))


# -------------------------------------------------------------------------- cylinder tyres
def test_the_largest_aligned_cylinder_is_the_tyre(tmp_path):
    hub, tread = cyl(0.04, 0.2), cyl(0.13, 0.1)
    m = load_rover(write(tmp_path, one_wheel(hub + tread)))
    assert (m.wheels[0].radius, m.wheels[0].width) == (0.13, 0.1)


@pytest.mark.parametrize("delta", [2e-6, 1e-4, 5e-4, 1.5e-3])
def test_near_miss_axle_found_with_a_warning(tmp_path, delta):
    """Roll π/2 + δ: the cylinder axis R e_z = (0, −cos δ, ... ) is δ off the joint axis."""
    rpy = f"{math.pi / 2 + delta!r} 0 0"
    m = load_rover(write(tmp_path, one_wheel(cyl(0.1, 0.05, rpy))))
    assert len(m.wheels) == 1
    lines = [w for w in m.warnings if "taken as aligned" in w]
    assert len(lines) == 1 and "'wheel'" in lines[0]
    got = float(lines[0].split("axis ")[1].split(" rad")[0])
    assert got == pytest.approx(delta, rel=1e-2)


def test_rpy_written_with_two_decimals_of_pi_is_a_near_miss(tmp_path):
    """The issue's own wheel: rpy="-1.57 0 3.14".  Its cylinder axis, from Rz(3.14) Rx(−1.57)
    written out: (−sin 3.14 · sin 1.57, cos 3.14 · sin 1.57, cos 1.57) against the y axis."""
    v = np.array([-math.sin(3.14) * math.sin(1.57), math.cos(3.14) * math.sin(1.57), math.cos(1.57)])
    delta = math.atan2(np.linalg.norm(np.cross(v, [0, 1, 0])), abs(v[1]))
    assert 1e-3 < delta < ALIGN_TOL
    m = load_rover(write(tmp_path, one_wheel(cyl(0.1, 0.05, "-1.57 0 3.14"))))
    assert len(m.wheels) == 1 and any("taken as aligned" in w for w in m.warnings)
    got = float([w for w in m.warnings if "taken as aligned" in w][0].split("axis ")[1].split(" rad")[0])
    assert got == pytest.approx(delta, rel=1e-2)


def test_exactly_aligned_axle_gives_no_warning(tmp_path):
    m = load_rover(write(tmp_path, one_wheel(cyl(0.1, 0.05))))
    assert m.warnings == ()


@pytest.mark.parametrize("delta", [3e-3, 0.05, math.pi / 2])
def test_misaligned_axle_rejected_with_a_line(tmp_path, delta):
    rpy = f"{math.pi / 2 + delta!r} 0 0"
    text = one_wheel(cyl(0.1, 0.05, rpy))
    with pytest.raises(ModelError) as exc:
        load_rover(write(tmp_path, text))
    msg = str(exc.value)
    assert "\n" not in msg and "no wheel found" in msg and "off the joint axis" in msg
    # a second, good wheel: the rover loads and the rejected candidate is one warning line
    good = ('<link name="w2">' + INERTIAL.format(m=1.0, i=0.01) + cyl(0.1, 0.05) + '</link>'
            '<joint name="w2_joint" type="continuous"><parent link="base"/><child link="w2"/>'
            '<origin xyz="0 -0.3 -0.1"/><axis xyz="0 1 0"/></joint>')
    m = load_rover(write(tmp_path, text.replace("</robot>", good + "</robot>"), "two.urdf"))
    assert [w.name for w in m.wheels] == ["w2"]
    rejected = [w for w in m.warnings if "'wheel_joint'" in w]
    assert len(rejected) == 1 and "is not a wheel" in rejected[0] and "off the joint axis" in rejected[0]


def test_non_tyre_shapes_and_bare_links_are_said_to_be_rejected(tmp_path):
    sphere = '<collision><geometry><sphere radius="0.05"/></geometry></collision>'
    extra = ('<link name="lidar">' + INERTIAL.format(m=0.2, i=1e-4) + '</link>'
             '<joint name="lidar_spin" type="continuous"><parent link="base"/><child link="lidar"/>'
             '<origin xyz="0 0 0.2"/><axis xyz="0 0 1"/></joint>'
             '<link name="ball">' + INERTIAL.format(m=0.2, i=1e-4) + sphere + '</link>'
             '<joint name="ball_joint" type="continuous"><parent link="base"/><child link="ball"/>'
             '<origin xyz="0.3 0 -0.15"/><axis xyz="0 1 0"/></joint>')
    m = load_rover(write(tmp_path, one_wheel(cyl(0.1, 0.05), extra=extra)))
    assert [w.name for w in m.wheels] == ["wheel"]
    assert any("'lidar_spin'" in w and "no <collision>" in w for w in m.warnings)
    assert any("'ball_joint'" in w and "sphere is not a tyre" in w for w in m.warnings)


def test_eccentric_cylinder_rejected(tmp_path):
    with pytest.raises(ModelError, match="centre is 0.02 m off the joint axis"):
        load_rover(write(tmp_path, one_wheel(cyl(0.1, 0.05, xyz="0.02 0 0"))))


def test_cylinder_centre_projected_onto_the_axle(tmp_path):
    """An offset along the axle is the wheel's centre (a hub on a stub axle)."""
    m = load_rover(write(tmp_path, one_wheel(cyl(0.1, 0.05, xyz="0 0.04 0"))))
    np.testing.assert_allclose(m.wheels[0].J_p_O, [0.0, 0.04, 0.0], atol=TOL["centre"])


# --------------------------------------------------------------------------- explicit wheels
def test_explicit_wheel_without_collision_needs_radius_and_width(tmp_path):
    p = write(tmp_path, one_wheel("", joint="revolute"))
    with pytest.raises(ModelError, match="link 'wheel' has no tyre.*give its radius and width"):
        load_rover(p, wheel_links=["wheel"])
    m = load_rover(p, wheel_links=[{"link": "wheel", "radius": 0.2, "width": 0.07}])
    w = m.wheels[0]
    assert (w.radius, w.width, w.source) == (0.2, 0.07, "given")
    m = load_rover(p, wheel_links=["wheel"], wheel_radius=0.3, wheel_width=0.1)
    assert (m.wheels[0].radius, m.wheels[0].width) == (0.3, 0.1)


def test_explicit_wheel_on_a_fixed_joint_is_an_error(tmp_path):
    p = write(tmp_path, one_wheel(cyl(0.1, 0.05), joint="fixed"))
    with pytest.raises(ModelError, match="on the fixed joint 'wheel_joint'"):
        load_rover(p, wheel_links=["wheel"])


def test_wheel_without_inertial_is_an_error(tmp_path):
    with pytest.raises(ModelError, match=r"(link 'wheel'|joint 'wheel_joint').*(inertial|mass)"):
        load_rover(write(tmp_path, one_wheel(cyl(0.1, 0.05), wheel_inertial=False)))


# ------------------------------------------------------------------- forward, sides, signs
def _rolls(model) -> np.ndarray:
    """Where a positive spin rolls each wheel, in the base frame: a × e_z (DESIGN §3)."""
    axles = model.wheel_centres(model.neutral())[1]
    return np.cross(axles, [0.0, 0.0, 1.0])


def test_mirrored_axles_get_signs_that_roll_forward():
    m = load_rover(MIRROR, forward="-y")
    np.testing.assert_array_equal(m.forward, [0.0, -1.0, 0.0])
    fw = np.array([0.0, -1.0, 0.0])
    for w, roll in zip(m.wheels, _rolls(m)):
        assert w.sign * float(roll @ fw) > 0.99  # σ (a × e_z) · f = +1
    assert {w.name: w.side for w in m.wheels} == {
        "front_left_wheel": "left", "rear_left_wheel": "left",
        "front_right_wheel": "right", "rear_right_wheel": "right"}
    assert [w.sign for w in m.wheels] == [1.0, 1.0, -1.0, -1.0]


def test_forward_along_the_axles_normal_is_a_guess_with_a_warning():
    m = load_rover(MIRROR)
    np.testing.assert_array_equal(m.forward, [0.0, 1.0, 0.0])
    assert any("model.forward" in w and "+y" in w for w in m.warnings)


def test_rep103_forward_for_the_project_rovers():
    root = pathlib.Path(__file__).parents[1] / "models" / "urdf"
    for name in ("rocker_bogie", "four_wheel"):
        m = load_rover(root / f"{name}.urdf")
        np.testing.assert_array_equal(m.forward, [1.0, 0.0, 0.0])
        assert all(w.sign == 1.0 for w in m.wheels)
        y = m.wheel_centres(m.neutral())[0][:, 1]
        assert all((w.side == "left") == (yi > 0) for w, yi in zip(m.wheels, y))
        assert m.warnings == ()


def test_bad_forward_value_names_the_field():
    with pytest.raises(ModelError, match="model.forward"):
        load_rover(MIRROR, forward="+z")


# ----------------------------------------------------------------------------- command line
def _run_cli(capsys, *argv):
    from rover_sim.cli import main

    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_check_prints_wheels_forward_and_joints(capsys):
    rc, out, err = _run_cli(capsys, "check", ROBOTS / "mirror4_drive.toml")
    assert rc == 0 and err == ""
    assert "forward -y: [model] forward = '-y'" in out
    for name, side, sign in (("front_left_wheel", "left", "+"), ("front_right_wheel", "right", "-")):
        line = [ln for ln in out.splitlines() if f"wheel    {name}" in ln][0]
        assert f"r {gen.M4_R:.4f} m  b {gen.M4_B:.4f} m  {side}" in line and f"{sign}spin forward" in line
    rc, out, err = _run_cli(capsys, "check", ROBOTS / "sixwheel_drive.toml")
    assert rc == 0
    for j in ("front_left_pivot", "front_right_pivot", "rear_left_pivot", "rear_right_pivot"):
        (line,) = [ln for ln in out.splitlines() if f"joint  {j} " in ln]
        assert "held at its initial position" in line


@pytest.mark.parametrize("value, field", [
    ('[{link = "front_left_wheel", radius = -1}]', "model.wheels[0].radius"),
    ('[{link = "front_left_wheel", size = 1}]', "model.wheels[0].size"),
    ('[{radius = 0.1}]', "model.wheels[0]"),
    ('["ghost_link"]', "model.wheels"),
    ('"+z"', None),
])
def test_bad_wheel_and_forward_keys_exit_2(capsys, value, field):
    key = "model.forward" if field is None else "model.wheels"
    rc, out, err = _run_cli(capsys, "check", ROBOTS / "mirror4_drive.toml", "--set", f"{key}={value}")
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert f": {field or key}: " in err, err
