"""Writes the mesh rover used by the playback tests (run from anywhere; the outputs are committed).

    python tests/robots/playback/make_fixture.py

``playback_rover_description/`` is laid out as a ROS package (``package.xml``, ``urdf/``,
``meshes/``) so that ``package://playback_rover_description/...`` resolves by searching the
URDF's ancestor directories.  The rover (floating base, four wheels r = 0.10 m, b = 0.06 m on
continuous joints with collision cylinders, so rover_sim finds them) has one visual of each mesh
format and two visuals whose files are deliberately missing:

- ``base_link``: ``chassis.stl`` (binary STL: a hull and a cabin, two boxes), green URDF
  material, collision box;
- the wheels: ``wheel.obj`` (a unit cylinder along z with 32 sides), ``scale="0.1 0.1 0.06"``
  and ``rpy="pi/2 0 0"`` in the visual origin, a relative path (``../meshes/wheel.obj``);
- ``mast``: ``mast.dae`` (COLLADA: a post and a camera head), written in millimetres with
  ``<unit meter="0.001"/>`` and ``Z_UP`` as ROS exporters do; no URDF material: its colour is the
  DAE's own magenta material.  (A ``file://`` URI is absolute, so not committable: the unit tests
  cover it.)
- ``antenna``: visual ``package://.../meshes/antenna.stl``, **missing**, cyan URDF material,
  collision cylinder: playback falls back to the cylinder;
- ``bumper``: visual ``package://.../meshes/bumper_detailed.dae``, **missing**, collision mesh
  ``bumper_collision.stl`` (present): playback falls back to the collision mesh.

Masses: hull 12 kg, wheels 1.5 kg each, mast 0.8 kg, antenna 0.1 kg, bumper 0.5 kg.
"""
from __future__ import annotations

import os

import numpy as np
import trimesh

HERE = os.path.dirname(os.path.abspath(__file__))
PKG = os.path.join(HERE, "playback_rover_description")

R, B = 0.10, 0.06          # wheel radius, width, m
HULL = (0.50, 0.30, 0.12)  # m
WHEEL_XY = (0.18, 0.19)    # m, wheel centre offsets from the base origin (x, ±y)
WHEEL_Z = -0.04            # m


def box(size, at):
    m = trimesh.creation.box(size)
    m.apply_translation(at)
    return m


def chassis() -> trimesh.Trimesh:
    hull = box(HULL, (0, 0, 0))
    cabin = box((0.22, 0.24, 0.08), (-0.06, 0, 0.10))
    return trimesh.util.concatenate([hull, cabin])


def mast() -> trimesh.Trimesh:
    post = box((0.03, 0.03, 0.25), (0, 0, 0.125))
    head = box((0.06, 0.14, 0.05), (0.01, 0, 0.275))
    m = trimesh.util.concatenate([post, head])
    m.apply_scale(1000.0)  # the file is in millimetres (its <unit> says so)
    return m


MAST_RGBA = (0.84, 0.094, 0.8, 1.0)  # the DAE's own diffuse colour (magenta)


def bumper() -> trimesh.Trimesh:
    return box((0.05, 0.34, 0.06), (0, 0, 0))


def dae_text(mesh) -> str:
    """trimesh's COLLADA with the asset a ROS exporter writes (millimetres, Z up) and without
    the random ids and time stamps, and with its diffuse colour (trimesh writes black), so that the file is the same on every run."""
    import re

    text = trimesh.exchange.dae.export_collada(mesh).decode("utf-8")
    ids = {}
    text = re.sub(r"[0-9a-f]{32}", lambda m: ids.setdefault(m.group(0), f"id{len(ids)}"), text)
    text = re.sub(r"(<diffuse>\s*<color>)[^<]*(</color>)",
                  lambda m: m.group(1) + " ".join(map(str, MAST_RGBA)) + m.group(2), text, count=1)
    return re.sub(r"<asset>.*?</asset>", "<asset>\n    <unit meter=\"0.001\" name=\"millimeter\"/>"
                  "\n    <up_axis>Z_UP</up_axis>\n  </asset>", text, count=1, flags=re.S)


URDF = """<?xml version="1.0"?>
<!-- Written by tests/robots/playback/make_fixture.py: a four-wheel rover with STL, OBJ and DAE
     visuals, package:// and relative mesh paths, and two visuals whose files are missing
     (antenna: falls back to its collision cylinder; bumper: to its collision mesh). -->
<robot name="playback_mesh_rover">
  <material name="green"><color rgba="0.15 0.70 0.20 1"/></material>
  <material name="tyre"><color rgba="0.18 0.18 0.20 1"/></material>
  <material name="cyan"><color rgba="0.10 0.80 0.85 1"/></material>

  <link name="base_link">
    <inertial><origin xyz="0 0 0"/><mass value="12.0"/>
      <inertia ixx="0.1044" ixy="0" ixz="0" iyy="0.2644" iyz="0" izz="0.34"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="package://playback_rover_description/meshes/chassis.stl"/></geometry>
      <material name="green"/></visual>
    <collision><geometry><box size="{hx} {hy} {hz}"/></geometry></collision>
  </link>
{wheels}
  <link name="mast">
    <inertial><origin xyz="0 0 0.15"/><mass value="0.8"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0.3"/>
      <geometry><mesh filename="package://playback_rover_description/meshes/mast.dae"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><box size="0.06 0.14 0.3"/></geometry></collision>
  </link>
  <joint name="mast_joint" type="fixed">
    <parent link="base_link"/><child link="mast"/><origin xyz="0.15 0 0.06"/>
  </joint>

  <link name="antenna">
    <inertial><origin xyz="0 0 0.1"/><mass value="0.1"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.00001"/></inertial>
    <visual><origin xyz="0 0 0.1"/>
      <geometry><mesh filename="package://playback_rover_description/meshes/antenna.stl"/></geometry>
      <material name="cyan"/></visual>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.02" length="0.2"/></geometry></collision>
  </link>
  <joint name="antenna_joint" type="fixed">
    <parent link="base_link"/><child link="antenna"/><origin xyz="-0.2 0.1 0.06" rpy="0.2 0 0"/>
  </joint>

  <link name="bumper">
    <inertial><mass value="0.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.005"/></inertial>
    <visual><geometry><mesh filename="package://playback_rover_description/meshes/bumper_detailed.dae"/></geometry></visual>
    <collision><origin xyz="0.01 0 0" rpy="0 0.25 0"/>
      <geometry><mesh filename="package://playback_rover_description/meshes/bumper_collision.stl"/></geometry></collision>
  </link>
  <joint name="bumper_joint" type="fixed">
    <parent link="base_link"/><child link="bumper"/><origin xyz="0.28 0 -0.02"/>
  </joint>
</robot>
"""

WHEEL = """
  <link name="{name}_wheel">
    <inertial><mass value="1.5"/>
      <inertia ixx="0.00420" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.00420"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><mesh filename="../meshes/wheel.obj" scale="{r} {r} {b}"/></geometry>
      <material name="tyre"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="{r}" length="{b}"/></geometry></collision>
  </link>
  <joint name="{name}_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="{name}_wheel"/>
    <origin xyz="{x} {y} {z}"/><axis xyz="0 1 0"/>
  </joint>"""


def main(pkg: str = PKG) -> None:
    """Write the package under ``pkg`` (default: next to this script)."""
    meshes, urdf_dir = os.path.join(pkg, "meshes"), os.path.join(pkg, "urdf")
    os.makedirs(meshes, exist_ok=True)
    os.makedirs(urdf_dir, exist_ok=True)
    chassis().export(os.path.join(meshes, "chassis.stl"))          # binary STL
    bumper().export(os.path.join(meshes, "bumper_collision.stl"))
    wheel = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=32)
    wheel.export(os.path.join(meshes, "wheel.obj"), include_texture=False)
    with open(os.path.join(meshes, "mast.dae"), "w", encoding="utf-8") as fh:
        fh.write(dae_text(mast()))
    for missing in ("antenna.stl", "bumper_detailed.dae"):
        path = os.path.join(meshes, missing)
        if os.path.exists(path):
            os.remove(path)
    wheels = "".join(WHEEL.format(name=n, r=R, b=B, x=sx * WHEEL_XY[0], y=sy * WHEEL_XY[1], z=WHEEL_Z)
                     for n, sx, sy in (("front_left", 1, 1), ("front_right", 1, -1),
                                       ("rear_left", -1, 1), ("rear_right", -1, -1)))
    with open(os.path.join(urdf_dir, "mesh_rover.urdf"), "w", encoding="utf-8") as fh:
        fh.write(URDF.format(hx=HULL[0], hy=HULL[1], hz=HULL[2], wheels=wheels))
    with open(os.path.join(pkg, "package.xml"), "w", encoding="utf-8") as fh:
        fh.write('<?xml version="1.0"?>\n<package format="3">\n'
                 "  <name>playback_rover_description</name>\n  <version>0.0.1</version>\n"
                 "  <description>rover_sim playback test fixture (generated by "
                 "make_fixture.py)</description>\n"
                 '  <maintainer email="rover_sim@example.org">rover_sim</maintainer>\n'
                 "  <license>MIT</license>\n</package>\n")


if __name__ == "__main__":
    main()
