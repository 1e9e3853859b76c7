"""Robot descriptions as ROS users have them (rover_sim.urdf_input): package:// and file://
paths, xacro, mimic on a fixed joint, physics validation, and one-line errors with the C++
parser's noise captured.

Physics oracles: the triangle inequality and positive definiteness are checked against inertia
tensors built here from principal moments and a rotation (an independent construction), and the
bad-input contract (exit 2, one stderr line naming the file and the link or joint, no traceback,
no file written) through the real command line, in a subprocess where the C++ parser's file
descriptor 2 is real.
"""
from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

from rover_sim.cli import main
from tests.cli_helpers import run_cli, subprocess_env as _env
from rover_sim.model import ModelError, load_rover
from rover_sim.urdf_input import (UrdfInputError, check_inertia, find_package, read_urdf,
                                  resolve_uri)

ROOT = pathlib.Path(__file__).parents[1]
ROBOTS = ROOT / "tests" / "robots"
PKG = ROBOTS / "sixwheel_description"
SIX = PKG / "urdf" / "sixwheel.urdf"
SIX_XACRO = PKG / "urdf" / "sixwheel.urdf.xacro"

TOL = {
    "triangle_rtol": 1e-4,   # rover_sim.urdf_input.TRIANGLE_RTOL, of tr I
}

GOOD = """<robot name="t">
  <link name="base"><inertial><mass value="{base_mass}"/>
    <inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="{ixy}" ixz="0" iyz="0"/></inertial></link>
  <link name="wheel"><inertial><mass value="{wheel_mass}"/>
    <inertia ixx="0.01" iyy="0.02" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.05"/></geometry></collision></link>
  <joint name="wheel_joint" type="continuous"><parent link="base"/><child link="wheel"/>
    <origin xyz="{origin}"/><axis xyz="{axis}"/></joint>
</robot>"""
GOOD_VALUES = dict(base_mass="10", ixx="1", iyy="1", izz="1", ixy="0", wheel_mass="1",
                   origin="0 0.3 -0.1", axis="0 1 0")


def urdf(tmp_path, name="r.urdf", **kw) -> pathlib.Path:
    p = tmp_path / name
    p.write_text(GOOD.format(**{**GOOD_VALUES, **kw}))
    return p


def scenario(tmp_path, model_lines: str, name: str = "s.toml") -> pathlib.Path:
    p = tmp_path / name
    p.write_text(f"""name = "t"
[model]
{model_lines}
[terrain]
kind = "flat"
[contact]
law = "coulomb"
[sim]
dt = 0.001
duration = 0.02
""")
    return p




# ----------------------------------------------------------------------------- packages
def test_package_found_in_an_ancestor_and_by_package_xml(tmp_path):
    assert find_package("sixwheel_description", str(PKG / "urdf")) == str(PKG)
    # a workspace ws/src/<dir whose package.xml names the package>/urdf
    ws = tmp_path / "ws" / "src"
    shutil.copytree(PKG, ws / "some_dir")
    assert find_package("sixwheel_description", str(ws / "some_dir" / "urdf")) == str(ws / "some_dir")
    # from a sibling directory: the package is a child of an ancestor
    (ws / "other" / "urdf").mkdir(parents=True)
    assert find_package("sixwheel_description", str(ws / "other" / "urdf")) == str(ws / "some_dir")
    assert find_package("no_such_package", str(ws / "other")) is None


def test_explicit_package_map_wins(tmp_path):
    elsewhere = tmp_path / "meshes_here"
    shutil.copytree(PKG / "meshes", elsewhere / "meshes")
    got = resolve_uri("package://sixwheel_description/meshes/wheel.stl", str(PKG / "urdf"),
                      {"sixwheel_description": str(elsewhere)})
    assert got == str(elsewhere / "meshes" / "wheel.stl")


def test_file_uris(tmp_path):
    assert resolve_uri("file:///abs/x.stl", "/base") == "/abs/x.stl"
    assert resolve_uri("file://meshes/x.stl", "/base") == "/base/meshes/x.stl"
    assert resolve_uri("meshes/x.stl", "/base") == "/base/meshes/x.stl"


def test_urdf_copied_away_from_its_package_needs_the_map(tmp_path, capsys):
    """The same URDF outside the package tree: the meshes resolve only through [model] packages."""
    shutil.copy(SIX, tmp_path / "six.urdf")
    with pytest.raises(ModelError, match="does not resolve"):
        load_rover(tmp_path / "six.urdf")
    rel = os.path.relpath(PKG, tmp_path)
    s = scenario(tmp_path, f'urdf = "six.urdf"\npackages = {{ sixwheel_description = "{rel}" }}')
    rc, out, err = run_cli(capsys, "check", s)
    assert rc == 0, err
    assert out.count("(mesh wheel.stl)") == 6


def test_meshes_resolved_in_the_xml_pinocchio_and_playback_read(tmp_path):
    src = read_urdf(SIX)
    assert src.unresolved == []
    assert src.meshes["package://sixwheel_description/meshes/wheel.stl"] == str(PKG / "meshes" / "wheel.stl")
    assert "package://" not in src.xml


# --------------------------------------------------------------------------------- xacro
def test_xacro_expands_to_the_urdf():
    a, b = read_urdf(SIX), read_urdf(SIX_XACRO)
    def names(src):
        return sorted((e.tag, e.get("name")) for e in src.root if e.tag in ("link", "joint"))
    assert names(a) == names(b)
    lim = {j.get("name"): j.find("limit").get("lower") for j in b.joints() if j.find("limit") is not None}
    assert set(float(v) for v in lim.values()) == {-0.5}


def test_xacro_args_reach_the_model(tmp_path):
    m = load_rover(SIX_XACRO, xacro_args={"steer_limit": "0.25"})
    assert set(m.limits.values()) == {(-0.25, 0.25)}


def test_xacro_error_is_one_line(tmp_path):
    bad = tmp_path / "bad.urdf.xacro"
    bad.write_text('<robot name="b" xmlns:xacro="http://www.ros.org/wiki/xacro">'
                   '<link name="${undefined_property}"/></robot>')
    with pytest.raises(ModelError) as exc:
        load_rover(bad)
    msg = str(exc.value)
    assert msg.startswith(f"{bad}: model.urdf: xacro: ") and "undefined_property" in msg
    assert "\n" not in msg


def test_xacro_find_of_a_missing_package_names_it(tmp_path):
    bad = tmp_path / "find.xacro"
    bad.write_text('<robot name="b" xmlns:xacro="http://www.ros.org/wiki/xacro">'
                   '<link name="a"><visual><geometry><mesh filename="$(find ghost_pkg)/m.stl"/>'
                   '</geometry></visual></link></robot>')
    with pytest.raises(ModelError, match="package 'ghost_pkg'"):
        load_rover(bad)


def test_scenario_runs_the_xacro_with_args(tmp_path, capsys):
    rel = os.path.relpath(SIX_XACRO, tmp_path)
    s = scenario(tmp_path, f'urdf = "{rel}"\nxacro_args = {{ steer_limit = 0.3 }}')
    rc, out, err = run_cli(capsys, "check", s)
    assert rc == 0, err
    assert out.count("(mesh wheel.stl)") == 6


# ---------------------------------------------------------------------- mimic on a fixed joint
def test_mimic_on_a_fixed_joint_is_a_warning(tmp_path):
    text = GOOD.format(**GOOD_VALUES).replace("</robot>", """
  <link name="cam"><inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="cam_mount" type="fixed"><parent link="base"/><child link="cam"/>
    <mimic joint="wheel_joint" multiplier="1"/></joint></robot>""")
    p = tmp_path / "m.urdf"
    p.write_text(text)
    m = load_rover(p)
    assert m.mimics == ()
    assert any("joint 'cam_mount'" in w and "mimic" in w and "fixed" in w for w in m.warnings)


# ------------------------------------------------------------------------ physics validation
def _rot(rng) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q * np.sign(np.diag(R))


@pytest.mark.parametrize("moments, ok", [((1.0, 2.0, 2.5), True), ((1.0, 1.0, 2.0), True),
                                         ((1.0, 1.0, 2.0 * (1 + 0.5 * 1e-4)), True),
                                         ((1.0, 1.0, 3.0), False), ((0.1, 0.2, 0.31), False)])
def test_triangle_inequality_in_any_orientation(moments, ok):
    """Rotated tensors R diag(I) Rᵀ: the check sees principal moments, not the axes written."""
    rng = np.random.default_rng(7)
    for _ in range(5):
        R = _rot(rng)
        I = R @ np.diag(moments) @ R.T
        if ok:
            check_inertia(I, "w")
        else:
            with pytest.raises(UrdfInputError, match="triangle inequality"):
                check_inertia(I, "w")


def test_not_positive_definite_in_any_orientation():
    rng = np.random.default_rng(3)
    for moments in ((-0.1, 1.0, 1.0), (0.0, 1.0, 1.0)):
        R = _rot(rng)
        with pytest.raises(UrdfInputError, match="not positive definite"):
            check_inertia(R @ np.diag(moments) @ R.T, "w")


def test_point_mass_is_a_warning():
    warnings = []
    check_inertia(np.zeros((3, 3)), "w", warnings)
    assert warnings and "point mass" in warnings[0]


BAD_PHYSICS = {  # case: (URDF values, what the line must name)
    "zero_mass": (dict(wheel_mass="0"), "link 'wheel': mass must be > 0"),
    "negative_mass": (dict(base_mass="-3"), "link 'base': mass must be > 0"),
    "nan_mass": (dict(wheel_mass="nan"), "link 'wheel': mass value: must be finite"),
    "inf_mass": (dict(base_mass="inf"), "link 'base': mass value: must be finite"),
    "text_mass": (dict(base_mass="heavy"), "link 'base': mass value: not numbers"),
    "negative_inertia": (dict(ixx="-1"), "link 'base': inertia is not positive definite"),
    "not_pd_inertia": (dict(ixy="2"), "link 'base': inertia is not positive definite"),
    "triangle": (dict(izz="3"), "link 'base': inertia violates the triangle inequality"),
    "nan_inertia": (dict(iyy="nan"), "link 'base': inertia iyy: must be finite"),
    "zero_axis": (dict(axis="0 0 0"), "joint 'wheel_joint': axis xyz is zero"),
    "nan_axis": (dict(axis="0 nan 0"), "joint 'wheel_joint' axis xyz: must be finite"),
    "nan_origin": (dict(origin="0 inf 0"), "joint 'wheel_joint' origin xyz: must be finite"),
}


@pytest.mark.parametrize("radius, length", [("0", "0.05"), ("-0.1", "0.05"), ("nan", "0.05"),
                                             ("0.1", "inf"), ("abc", "0.05"), (None, "0.05")])
def test_bad_tyre_dimensions_name_the_link(tmp_path, radius, length):
    text = GOOD.format(**GOOD_VALUES)
    attr = f'radius="{radius}" ' if radius is not None else ""
    text = text.replace('radius="0.1" length="0.05"', f'{attr}length="{length}"')
    p = tmp_path / "c.urdf"
    p.write_text(text)
    with pytest.raises(ModelError) as exc:
        load_rover(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: model.urdf: link 'wheel': collision cylinder") and "\n" not in msg


@pytest.mark.parametrize("case", sorted(BAD_PHYSICS))
@pytest.mark.parametrize("command", ["run", "check"])
def test_bad_physics_exit_2_naming_the_link_or_joint(case, command, tmp_path, capsys):
    values, words = BAD_PHYSICS[case]
    p = urdf(tmp_path, **values)
    s = scenario(tmp_path, 'urdf = "r.urdf"')
    out = tmp_path / "t.npz"
    rc, stdout, err = run_cli(capsys, command, s, *(["-o", out] if command == "run" else []))
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"rover-sim: {s}: model.urdf: {p}: "), lines[0]
    assert words in lines[0], lines[0]
    assert "Traceback" not in err and not out.exists()


def test_a_link_moving_no_mass_names_its_joint(tmp_path):
    """A joint whose child subtree has no <inertial>: M(q₀) singular, the joint named."""
    text = GOOD.format(**GOOD_VALUES).replace("</robot>", """
  <link name="flap"/>
  <joint name="flap_joint" type="revolute"><parent link="base"/><child link="flap"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>""")
    p = tmp_path / "f.urdf"
    p.write_text(text)
    with pytest.raises(ModelError, match=r"joint 'flap_joint' \(link 'flap'\): moves no mass"):
        load_rover(p)


STRUCTURE = {
    "no_child": ("<joint name='j' type='fixed'><parent link='base'/></joint>", "joint 'j': no <child"),
    "unknown_link": ("<joint name='j' type='fixed'><parent link='base'/><child link='ghost'/></joint>",
                     "child link 'ghost'"),
    "bad_type": ("<joint name='j' type='hinge'><parent link='base'/><child link='x'/></joint><link name='x'/>",
                 "unknown type 'hinge'"),
    "no_limit": ("<joint name='j' type='revolute'><parent link='base'/><child link='x'/></joint>"
                 "<link name='x'><inertial><mass value='1'/><inertia ixx='1' iyy='1' izz='1'/></inertial></link>",
                 "joint 'j': a revolute joint needs <limit"),
    "two_roots": ("<link name='stray'/>", "Two root links found"),
}


@pytest.mark.parametrize("case", sorted(STRUCTURE))
def test_structure_errors_one_line(case, tmp_path):
    extra, words = STRUCTURE[case]
    p = tmp_path / "x.urdf"
    p.write_text(GOOD.format(**GOOD_VALUES).replace("</robot>", extra + "</robot>"))
    with pytest.raises(ModelError) as exc:
        load_rover(p)
    assert words in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("text, words", [
    ("<robot name='x'><link name='a'>", "not a valid URDF (XML"),
    ("<sdf version='1.6'/>", "root element is <sdf>"),
    ("<robot name='x'><link name='a'/><link name='b'/></robot>", "Two root links found"),
    ("<robot name='x'><link name='a'><inertial><mass value='nan'/></inertial></link></robot>",
     "mass value: must be finite"),
])
def test_parser_errors_are_one_line_in_a_real_process(tmp_path, text, words):
    """In a subprocess, so that what the C++ parser writes to fd 2 would show: one line only."""
    (tmp_path / "r.urdf").write_text(text)
    s = scenario(tmp_path, 'urdf = "r.urdf"')
    p = subprocess.run([sys.executable, "-m", "rover_sim", "check", str(s)], capture_output=True,
                       text=True, env=_env(), cwd=tmp_path, timeout=120)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert words in lines[0] and lines[0].startswith(f"rover-sim: {s}: model.urdf: ")
    assert "Traceback" not in p.stderr and "at line" not in p.stderr


def test_not_a_regular_file(tmp_path):
    d = tmp_path / "dir.urdf"
    d.mkdir()
    with pytest.raises(ModelError, match="is a directory, not a file"):
        load_rover(d)
    with pytest.raises(ModelError, match="not found"):
        load_rover(tmp_path / "missing.urdf")
    b = tmp_path / "bin.urdf"
    b.write_bytes(b"\xff\xfe\x00<robot")
    with pytest.raises(ModelError, match="not UTF-8"):
        load_rover(b)


# ------------------------------------------------------------------------------ fuzzing
from hypothesis import example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

NASTY = ["nan", "inf", "-inf", "-1", "0", "", "abc", "1 2", "1e400", "0x10", "1,5", "   ", "-0"]


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.sampled_from(sorted(GOOD_VALUES)), st.sampled_from(NASTY))
@example("axis", "0 0 0")
def test_any_bad_number_is_a_model_error_or_a_model(tmp_path_factory, key, value):
    """Whatever a URDF number is replaced by, load_rover gives a model or one ModelError line
    naming the file: never another exception."""
    d = tmp_path_factory.mktemp("fuzz")
    p = urdf(d, **{key: value})
    try:
        m = load_rover(p)
    except ModelError as exc:
        msg = str(exc)
        assert msg.startswith(str(p)) and "\n" not in msg
        return
    assert m.nw == 1 and np.isfinite(m.total_mass) and m.total_mass > 0
