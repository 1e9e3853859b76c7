"""Playback of a rover whose visuals are meshes (STL, OBJ, DAE), with fallbacks.

The fixture rover (``tests/robots/playback/``, written by its ``make_fixture.py``) has a
``package://`` STL chassis, relative-path OBJ wheels with a scale, a DAE mast in millimetres with
its own colour, and two visuals whose files are missing (one falls back to a collision cylinder,
one to a collision mesh).  Its trace comes from a short real run.  What playback draws is checked
against things that are not playback:

- poses: Pinocchio's own geometry model of the same URDF (``buildGeomFromUrdf``, which resolves
  ``package://`` itself) placed by ``updateGeometryPlacements`` at the trace's ``q``;
- vertices: the same files read by coal (assimp), the mesh loader Pinocchio uses;
- fallback origins and colours: the URDF's XML read here;
- the equivalent-inertia box: its box inertia in closed form, m (b² + c²)/12.
"""
from __future__ import annotations

import os
import pathlib
import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import trimesh
from scipy.spatial import cKDTree

from contact_laws import make_law
from rover_sim import playback
from rover_sim.integrator import JointCommand, Schedule, Simulator
from rover_sim.model import load_rover
from rover_sim.simulate import place_on_terrain, simulate
from rover_sim.terrain import Flat
from rover_sim.trace import read_trace, write_trace

from .test_playback import FakeVis, quat_matrix

TOL = {
    "pose": 1e-9,          # m and rotation-matrix entries: playback's FK against Pinocchio's
    "vertex": 1e-6,        # m: float32 vertices (≤ 0.3 m from their origin) against coal's
    "inertia": 1e-9,       # relative: the inertia box's moments against the URDF's
    "colour": 1.0 / 255,   # one step of an 8-bit colour
}

FIXTURE = pathlib.Path(__file__).resolve().parent / "robots" / "playback"
PKG_DIR = FIXTURE / "playback_rover_description"
URDF_PATH = str(PKG_DIR / "urdf" / "mesh_rover.urdf")
MESHES = PKG_DIR / "meshes"
WHEELS = [f"{n}_wheel" for n in ("front_left", "front_right", "rear_left", "rear_right")]
MISSING = {"antenna": "antenna.stl", "bumper": "bumper_detailed.dae"}


def mesh_rover_trace(path, urdf=URDF_PATH, duration=0.5, meta_extra=None):
    """A short real run of the mesh rover (wheels servoed up to 2 rad/s on flat ground)."""
    m = load_rover(urdf)
    cmds = [JointCommand("speed", tuple(w.joint for w in m.wheels), Schedule((0, 0.2), (0, 2.0)),
                         gain=5, limit=10)]
    sim = Simulator(m, Flat(), make_law("visco_elastic"), cmds, h=1e-3)
    tr = simulate(sim, place_on_terrain(m, Flat(), sink=0.0), np.zeros(m.nv), duration,
                  record_every=10)
    ch = dict(tr.channels)
    ch["wheel_names"] = np.array(tr.wheel_names)
    meta = dict(urdf=os.path.abspath(urdf), floating=True, law="visco_elastic",
                scenario="test_mesh_rover")
    meta.update(meta_extra or {})
    write_trace(str(path), ch, meta)
    return str(path)


@pytest.fixture(scope="module")
def mesh_trace(tmp_path_factory):
    return mesh_rover_trace(tmp_path_factory.mktemp("meshes") / "mesh_rover.npz")


@pytest.fixture(scope="module")
def mesh_scene(mesh_trace):
    vis = FakeVis()
    warnings = []
    pb = playback.build_scene(vis, read_trace(mesh_trace), warn=warnings.append)
    playback.animate(vis, pb)
    return vis, pb, warnings


def pinocchio_visuals(tmp_path):
    """Pinocchio's visual geometry model of the fixture (the visuals whose files exist: it
    refuses missing ones), coal reading the meshes; relative paths made absolute for the copy."""
    text = pathlib.Path(URDF_PATH).read_text(encoding="utf-8")
    text = text.replace('filename="../meshes/', f'filename="{MESHES}/')
    for f in MISSING.values():
        text = re.sub(r"<visual>(?:(?!</visual>).)*" + re.escape(f) + r".*?</visual>", "", text,
                      flags=re.S)
    copy = tmp_path / "mesh_rover_pin.urdf"
    copy.write_text(text, encoding="utf-8")
    model = pin.buildModelFromUrdf(str(copy), pin.JointModelFreeFlyer())
    geom = pin.buildGeomFromUrdf(model, str(copy), pin.VISUAL, package_dirs=[str(FIXTURE)])
    return model, geom


def node_pose(vis, link, f):
    """World placement of a link node at animation frame f, from its animation clip."""
    clip = vis.clips()[f"/meshcat/rover/{link}"]
    T = np.eye(4)
    T[:3, :3] = quat_matrix(clip.tracks["quaternion"].values[f])
    T[:3, 3] = clip.tracks["position"].values[f]
    return T


def xml_origin(el):
    org = el.find("origin")
    org = org.attrib if org is not None else {}
    T = np.eye(4)
    T[:3, :3] = pin.rpy.rpyToMatrix(*[float(x) for x in org.get("rpy", "0 0 0").split()])
    T[:3, 3] = [float(x) for x in org.get("xyz", "0 0 0").split()]
    return T


def rgb_of(hex_colour):
    return np.array([(hex_colour >> s & 0xFF) / 255 for s in (16, 8, 0)])


# ------------------------------------------------------------------------------ resolve_uri
def test_resolve_uri_package_file_and_relative_paths(tmp_path):
    ws = tmp_path / "ws" / "src"
    desc = ws / "my_robot_description"
    (desc / "urdf").mkdir(parents=True)
    (desc / "meshes").mkdir()
    urdf = desc / "urdf" / "robot.urdf"
    urdf.write_text("<robot/>")
    body = desc / "meshes" / "body.stl"
    body.write_bytes(b"x")
    # a package whose directory is not named after it (a cloned repository), found through its
    # package.xml, as a sibling of the URDF's package
    other = ws / "repo-checkout"
    (other / "meshes").mkdir(parents=True)
    (other / "package.xml").write_text("<package><name>other_pkg</name></package>")
    (other / "meshes" / "arm part.dae").write_bytes(b"x")
    mapped = tmp_path / "elsewhere"
    (mapped / "meshes").mkdir(parents=True)
    (mapped / "meshes" / "body.stl").write_bytes(b"x")

    r = playback.resolve_uri
    assert r("package://my_robot_description/meshes/body.stl", urdf) == str(body)
    assert (r("package://other_pkg/meshes/arm%20part.dae", urdf)
            == str(other / "meshes" / "arm part.dae"))
    # the explicit mapping comes first
    assert r("package://my_robot_description/meshes/body.stl", urdf,
             {"my_robot_description": str(mapped)}) == str(mapped / "meshes" / "body.stl")
    # ... and falls through to the search when it does not hold the file
    assert r("package://my_robot_description/meshes/body.stl", urdf,
             {"my_robot_description": str(tmp_path / "nowhere")}) == str(body)
    assert r("package://unknown_pkg/meshes/body.stl", urdf) is None
    assert r("package://my_robot_description/meshes/absent.stl", urdf) is None
    assert r("package://my_robot_description", urdf) is None
    assert r("file://" + str(body), urdf) == str(body)
    assert r("file://" + str(body).replace(" ", "%20"), urdf) == str(body)
    assert r("file://../meshes/body.stl", urdf) == str(body)
    assert r("../meshes/body.stl", urdf) == str(body)
    assert r(str(body), urdf) == str(body)
    assert r("meshes/body.stl", urdf) is None
    assert r("https://example.org/body.stl", urdf) is None


def test_fixture_package_resolves_from_the_urdf_ancestors():
    # the fixture's package:// URIs, as Pinocchio resolves them from an explicit package dir
    assert playback.resolve_uri("package://playback_rover_description/meshes/chassis.stl",
                                URDF_PATH) == str(MESHES / "chassis.stl")
    assert playback.resolve_uri("../meshes/wheel.obj", URDF_PATH) == str(MESHES / "wheel.obj")
    for f in MISSING.values():
        assert not (MESHES / f).exists()   # the fallbacks below depend on it


def test_the_committed_fixture_is_what_its_script_writes(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_fixture", FIXTURE / "make_fixture.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(str(tmp_path / "pkg"))
    made = sorted(p.relative_to(tmp_path / "pkg") for p in (tmp_path / "pkg").rglob("*")
                  if p.is_file())
    assert made == sorted(p.relative_to(PKG_DIR) for p in PKG_DIR.rglob("*") if p.is_file())
    for rel in made:
        a, b = tmp_path / "pkg" / rel, PKG_DIR / rel
        if rel.suffix in (".stl", ".obj", ".dae"):   # the same geometry (bytes vary by trimesh)
            ma, mb = (trimesh.load(str(x), force="mesh") for x in (a, b))
            np.testing.assert_array_equal(ma.vertices, mb.vertices, err_msg=str(rel))
            np.testing.assert_array_equal(ma.faces, mb.faces, err_msg=str(rel))
        else:
            assert a.read_bytes() == b.read_bytes(), rel


# ------------------------------------------------------------------------------ the scene
def test_mesh_visuals_are_mesh_objects_with_the_files_vertices(mesh_scene, tmp_path):
    vis, pb, _ = mesh_scene
    model, geom = pinocchio_visuals(tmp_path)
    by_link = {}
    for go in geom.geometryObjects:
        by_link.setdefault(model.frames[go.parentFrame].name, []).append(go)
    assert sorted(by_link) == sorted(["base_link", "mast", *WHEELS])
    unit = {".dae": 1e-3}   # mast.dae says <unit meter="0.001"/>: rviz's scale, coal ignores it
    for link, gos in by_link.items():
        (go,) = gos
        geometry, material = vis.objects[f"/meshcat/rover/{link}/visual_0"]
        assert isinstance(geometry, playback.MeshGeometry), link
        ours = geometry.vertices.astype(float)
        bvh = go.geometry
        theirs = np.array(bvh.vertices(), dtype=float)
        theirs *= unit.get(os.path.splitext(go.meshPath)[1], 1.0)
        # the same point sets (the readers split or join vertices differently)
        assert cKDTree(theirs).query(ours)[0].max() < TOL["vertex"], link
        assert cKDTree(ours).query(theirs)[0].max() < TOL["vertex"], link
        assert len(geometry.faces) >= bvh.num_tris, link
    # scale: the wheel OBJ is a unit cylinder scaled to r = 0.10 m, b = 0.06 m
    wheel = vis.objects["/meshcat/rover/front_left_wheel/visual_0"][0].vertices
    np.testing.assert_allclose(np.ptp(wheel, axis=0), [0.2, 0.2, 0.06], atol=1e-3)


def test_mesh_poses_match_pinocchio_geometry_placements(mesh_scene, mesh_trace, tmp_path):
    """Link node (animated) ∘ visual node (static) = Pinocchio's oMg of that visual, at the
    first, a middle and the last frame of the trace."""
    vis, pb, _ = mesh_scene
    tr = read_trace(mesh_trace)
    model, geom = pinocchio_visuals(tmp_path)
    data, gdata = model.createData(), pin.GeometryData(geom)
    s = pb.sampling
    assert s.n_frames >= 10
    checked = 0
    for f in (0, s.n_frames // 2, s.n_frames - 1):
        q = tr["q"][s.indices[f]]
        pin.updateGeometryPlacements(model, data, geom, gdata, q)
        for gi, go in enumerate(geom.geometryObjects):
            link = model.frames[go.parentFrame].name
            ours = node_pose(vis, link, f) @ vis.transforms[f"/meshcat/rover/{link}/visual_0"]
            np.testing.assert_allclose(ours, gdata.oMg[gi].homogeneous, atol=TOL["pose"],
                                       err_msg=f"{link} at frame {f}")
            checked += 1
    assert checked == 3 * 6
    # the wheels turned and the rover moved: the comparison is not of identities
    assert np.ptp(tr["q"][s.indices, 0]) > 0.05


def test_mesh_colours_from_the_urdf_or_the_file(mesh_scene):
    vis, _, _ = mesh_scene
    mat = lambda link: vis.objects[f"/meshcat/rover/{link}/visual_0"][1]  # noqa: E731
    np.testing.assert_allclose(rgb_of(mat("base_link").color), [0.15, 0.70, 0.20],
                               atol=TOL["colour"])
    np.testing.assert_allclose(rgb_of(mat("front_left_wheel").color), [0.18, 0.18, 0.20],
                               atol=TOL["colour"])
    # no URDF material on the mast: the DAE's own diffuse colour
    np.testing.assert_allclose(rgb_of(mat("mast").color), [0.84, 0.094, 0.80], atol=TOL["colour"])
    assert mat("base_link").properties.get("flatShading") is True


def test_a_mesh_files_own_colour_wins_over_the_urdf_material(tmp_path):
    """As rviz: the DAE's magenta stays under a URDF material; uncoloured STL parts take it."""
    urdf = _variant(tmp_path, lambda t: t.replace(
        "meshes/mast.dae\"/></geometry></visual>",
        "meshes/mast.dae\"/></geometry><material name=\"green\"/></visual>"))
    assert 'mast.dae"/></geometry><material name="green"/>' in open(urdf).read()
    m = load_rover(urdf)
    links = {lv.name: lv for lv in playback.link_visuals(
        urdf, m.pin_model, m, packages={"playback_rover_description": str(PKG_DIR)},
        warn=lambda w: None)}
    mast = links["mast"].visuals[0]
    np.testing.assert_allclose(rgb_of(mast.material.color), [0.84, 0.094, 0.80],
                               atol=TOL["colour"])
    chassis = links["base_link"].visuals[0]
    np.testing.assert_allclose(rgb_of(chassis.material.color), [0.15, 0.70, 0.20],
                               atol=TOL["colour"])


def test_missing_meshes_fall_back_to_collision_shapes_with_one_line_each(mesh_scene, capsys,
                                                                         mesh_trace):
    vis, pb, warnings = mesh_scene
    assert len(warnings) == 2 == len(pb.warnings)
    for link, f in MISSING.items():
        (w,) = [w for w in warnings if f"link '{link}'" in w]
        assert "\n" not in w and f"package://playback_rover_description/meshes/{f}" in w
        assert "not found" in w and "collision" in w
        assert f"/meshcat/rover/{link}/visual_0" not in vis.objects
    links = {ln.get("name"): ln for ln in ET.parse(URDF_PATH).getroot().findall("link")}
    # antenna: its collision cylinder, where the URDF puts it, in its visual's (cyan) colour
    geometry, material = vis.objects["/meshcat/rover/antenna/collision_0"]
    assert geometry.height == pytest.approx(0.2) and geometry.radiusTop == pytest.approx(0.02)
    R_cyl = np.eye(4)
    R_cyl[:3, :3] = pin.rpy.rpyToMatrix(np.pi / 2, 0, 0)   # three.js cylinders run along y
    np.testing.assert_allclose(vis.transforms["/meshcat/rover/antenna/collision_0"],
                               xml_origin(links["antenna"].find("collision")) @ R_cyl,
                               atol=1e-12)
    np.testing.assert_allclose(rgb_of(material.color), [0.10, 0.80, 0.85], atol=TOL["colour"])
    # bumper: its collision mesh (an STL that exists) at its collision origin
    geometry, _ = vis.objects["/meshcat/rover/bumper/collision_0"]
    assert isinstance(geometry, playback.MeshGeometry)
    np.testing.assert_allclose(np.ptp(geometry.vertices, axis=0), [0.05, 0.34, 0.06], atol=1e-6)
    np.testing.assert_allclose(vis.transforms["/meshcat/rover/bumper/collision_0"],
                               xml_origin(links["bumper"].find("collision")), atol=1e-12)
    # printed as one line each on stderr when no warn callback is given
    capsys.readouterr()
    playback.Playback(read_trace(mesh_trace), mesh_trace)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(e.startswith("rover-sim: warning: playback: ") for e in err)


def test_wheels_keep_their_spin_bars_and_arrows(mesh_scene):
    vis, pb, _ = mesh_scene
    for w in WHEELS:
        assert f"/meshcat/rover/{w}/visual_0" in vis.objects
        assert f"/meshcat/rover/{w}/spin_marker_0" in vis.objects
        assert f"/meshcat/forces/{w}/shaft/geom" in vis.objects


def _variant(tmp_path, edit):
    """A copy of the fixture URDF in tmp_path, edited; its package found through the mapping."""
    text = pathlib.Path(URDF_PATH).read_text(encoding="utf-8")
    text = text.replace('filename="../meshes/', f'filename="{MESHES}/')
    path = tmp_path / "variant.urdf"
    path.write_text(edit(text), encoding="utf-8")
    return str(path)


def test_inertia_box_when_neither_visual_nor_collision_can_be_drawn(tmp_path):
    """The antenna without its collision, and a massless marker link with nothing at all."""
    def edit(text):
        text = re.sub(r'(<link name="antenna">.*?)<collision>.*?</collision>', r"\1", text,
                      flags=re.S)
        return text.replace("</robot>", '<link name="tag"/><joint name="tag_joint" type="fixed">'
                            '<parent link="base_link"/><child link="tag"/></joint></robot>')

    urdf = _variant(tmp_path, edit)
    trace = mesh_rover_trace(tmp_path / "variant.npz", urdf, duration=0.05,
                             meta_extra={"model_input": {"packages": {
                                 "playback_rover_description": str(PKG_DIR)}}})
    vis, warnings = FakeVis(), []
    pb = playback.build_scene(vis, read_trace(trace), warn=warnings.append)
    assert "/meshcat/rover/base_link/visual_0" in vis.objects   # the mapping from the meta
    assert "/meshcat/rover/tag" in vis.transforms                # a node, no objects
    assert not [p for p in vis.objects if p.startswith("/meshcat/rover/tag/")]
    (w,) = [w for w in warnings if "'antenna'" in w]
    assert "inertia box" in w
    geometry, material = vis.objects["/meshcat/rover/antenna/inertia_box"]
    a, b, c = geometry.lengths
    m = 0.1   # kg, the URDF's
    moments = sorted(m / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b]))
    np.testing.assert_allclose(moments, sorted([0.0004, 0.0004, 0.00001]), rtol=TOL["inertia"])
    T = vis.transforms["/meshcat/rover/antenna/inertia_box"]
    np.testing.assert_allclose(T[:3, 3], [0, 0, 0.1], atol=1e-12)   # the inertial origin
    assert 0.15 < max(a, b, c) < 0.25   # ≈ the 0.2 m rod the inertia describes
    assert pb.links


# ------------------------------------------------------------------------------ size
def test_decimation_bounds_the_faces_and_moves_vertices_by_at_most_a_cell():
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=0.5)   # 81920 faces
    V, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    V2, F2, _, h = playback.decimate(V, F, 4000)
    assert 1000 < len(F2) <= 4000 and h > 0
    assert F2.min() >= 0 and F2.max() == len(V2) - 1     # every vertex used, indices valid
    # every original vertex has a kept vertex within a cell diagonal, and vice versa
    assert cKDTree(V2).query(V)[0].max() <= np.sqrt(3) * h
    assert cKDTree(V).query(V2)[0].max() <= np.sqrt(3) * h
    r = np.linalg.norm(V2, axis=1)
    assert np.all(r > 0.5 - np.sqrt(3) * h) and np.all(r <= 0.5 + 1e-12)
    # under the budget nothing changes
    V3, F3, _, h3 = playback.decimate(V, F, len(F))
    assert h3 == 0.0 and np.array_equal(V3, V) and np.array_equal(F3, F)


def test_meshes_over_the_budget_are_decimated_with_a_warning(tmp_path):
    big = tmp_path / "big_body.stl"
    trimesh.creation.icosphere(subdivisions=6, radius=0.2).export(str(big))   # 81920 faces

    def edit(text):
        return text.replace("package://playback_rover_description/meshes/chassis.stl", str(big))

    urdf = _variant(tmp_path, edit)
    m = load_rover(urdf)
    warnings = []
    links = playback.link_visuals(urdf, m.pin_model, m, warn=warnings.append, max_faces=20_000)
    faces = sum(len(v.geometry.faces) for lv in links for v in lv.visuals
                if isinstance(v.geometry, playback.MeshGeometry))
    assert faces <= 20_000 + 4 * playback.MESH_MIN_FACES
    (w,) = [w for w in warnings if "decimated" in w]
    assert "20000" in w and "\n" not in w


def test_export_embeds_the_meshes_in_one_offline_page(mesh_trace, tmp_path):
    """The page carries the vertex buffers itself (no file or URL of a mesh in it)."""
    import base64

    import umsgpack

    out = tmp_path / "mesh_rover.html"
    info = playback.export_html(mesh_trace, out, warn=lambda m: None)
    page = out.read_text(encoding="utf-8")
    assert info.size_bytes < 1.5e6   # viewer script 0.85 MB + a small rover and terrain
    assert not re.search(r"<(script|link|img|iframe)[^>]*\s(src|href)\s*=", page, re.I)
    raw = [base64.b64decode(c) for c in re.findall(r'^"([A-Za-z0-9+/=]+)",?$', page, re.M)]
    assert not [c for c in raw if b".stl" in c or b".dae" in c or b".obj" in c
                or b"package:" in c or b"file:" in c]
    cmds = [umsgpack.unpackb(c) for c in raw]
    objs = {c["path"]: c for c in cmds if c["type"] == "set_object"}
    chassis = objs["/meshcat/rover/base_link/visual_0"]["object"]["geometries"][0]
    pos = chassis["data"]["attributes"]["position"]["array"]
    V = np.frombuffer(pos.data, dtype=np.float32).reshape(-1, 3)
    np.testing.assert_allclose(np.ptp(V, axis=0), [0.5, 0.3, 0.2], atol=1e-6)
    assert chassis["data"]["index"]["type"] == "Uint16Array"


def test_page_size_with_a_heavy_mesh_stays_within_the_budget(mesh_trace, tmp_path):
    """An 81920-triangle chassis under a 20000-triangle budget: the page grows by less than
    30 bytes per kept triangle (positions float32, a Uint16 index, base64) over the light one."""
    big = tmp_path / "big_body.stl"
    trimesh.creation.icosphere(subdivisions=6, radius=0.2).export(str(big))
    urdf = _variant(tmp_path, lambda t: t.replace(
        "package://playback_rover_description/meshes/chassis.stl", str(big)))
    tr = read_trace(mesh_trace)
    heavy = tmp_path / "heavy.npz"
    write_trace(str(heavy), {k: v for k, v in tr.items() if k != "meta"},
                dict(tr["meta"], urdf=urdf))
    quiet = dict(warn=lambda m: None, max_faces=20_000)
    light = playback.export_html(mesh_trace, tmp_path / "light.html", **quiet)
    warnings = []
    info = playback.export_html(heavy, tmp_path / "heavy.html", warn=warnings.append,
                                max_faces=20_000)
    assert any("decimated" in w for w in warnings)
    assert info.size_bytes - light.size_bytes < 30 * 20_000, (info, light)


def test_a_mesh_with_parts_of_several_colours_gets_vertex_colours(tmp_path):
    parts = [trimesh.creation.box((0.1, 0.1, 0.1)), trimesh.creation.box((0.1, 0.1, 0.1))]
    parts[1].apply_translation((0.2, 0, 0))
    text = trimesh.exchange.dae.export_collada(parts).decode("utf-8")
    colours = iter(["1.0 0.0 0.0 1.0", "0.0 0.0 1.0 1.0"])
    text = re.sub(r"(<diffuse>\s*<color>)[^<]*(</color>)",
                  lambda m: m.group(1) + next(colours) + m.group(2), text)
    dae = tmp_path / "two_parts.dae"
    dae.write_text(text, encoding="utf-8")
    urdf = _variant(tmp_path, lambda t: t.replace(
        "package://playback_rover_description/meshes/chassis.stl", str(dae)))
    m = load_rover(urdf)
    links = {lv.name: lv for lv in playback.link_visuals(urdf, m.pin_model, m,
                                                          warn=lambda w: None)}
    v = links["base_link"].visuals[0]
    assert v.material.vertexColors and v.geometry.color is not None
    left = v.geometry.vertices[:, 0] < 0.1
    np.testing.assert_allclose(v.geometry.color[left], np.tile([1.0, 0, 0], (left.sum(), 1)))
    np.testing.assert_allclose(v.geometry.color[~left], np.tile([0, 0, 1.0], ((~left).sum(), 1)))


def test_an_unreadable_mesh_file_falls_back_too(tmp_path):
    bad = tmp_path / "broken.stl"
    bad.write_bytes(b"solid nothing\nthis is not an STL\n")
    urdf = _variant(tmp_path, lambda t: t.replace(
        "package://playback_rover_description/meshes/chassis.stl", str(bad)))
    m = load_rover(urdf)
    warnings = []
    links = {lv.name: lv for lv in playback.link_visuals(urdf, m.pin_model, m,
                                                          warn=warnings.append)}
    (w,) = [w for w in warnings if "'base_link'" in w]
    assert "cannot be read" in w and "\n" not in w
    (v,) = links["base_link"].visuals
    assert v.name == "collision_0" and list(v.geometry.lengths) == pytest.approx([0.5, 0.3, 0.12])


def test_a_urdf_without_visuals_is_drawn_from_its_collisions(tmp_path):
    urdf = _variant(tmp_path, lambda t: re.sub(r"<visual>.*?</visual>", "", t, flags=re.S))
    assert "<visual>" not in open(urdf).read()
    m = load_rover(urdf)
    warnings = []
    links = {lv.name: lv for lv in playback.link_visuals(
        urdf, m.pin_model, m, packages={"playback_rover_description": str(PKG_DIR)},
        warn=warnings.append)}
    assert [w for w in warnings if "no link has a visual" in w]
    assert [v.name for v in links["base_link"].visuals] == ["collision_0"]
    assert isinstance(links["bumper"].visuals[0].geometry, playback.MeshGeometry)
    for w in WHEELS:
        assert [v.name for v in links[w].visuals] == ["collision_0", "spin_marker_0",
                                                      "spin_marker_1"]


def test_xacro_rover_is_drawn_from_its_expansion(tmp_path):
    """A trace of a .xacro rover: playback expands it with the run's xacro_args and packages
    (meta.model_input) and draws every link of the expansion, as for the expanded URDF."""
    from rover_sim.cli import main

    robots = pathlib.Path(__file__).parent / "robots"
    out = tmp_path / "x.npz"
    assert main(["run", str(robots / "sixwheel_xacro_drive.toml"), "--set", "sim.duration=0.05",
                 "-o", str(out)]) == 0
    pb = playback.Playback(read_trace(out), str(out), warn=lambda m: None)
    expanded = load_rover(robots / "sixwheel_description" / "urdf" / "sixwheel.urdf.xacro",
                          xacro_args={"steer_limit": "0.5"})
    assert len(expanded.source.root.findall("link")) > 6
    assert {lv.name for lv in pb.links} == {ln.get("name")
                                            for ln in expanded.source.root.findall("link")}
