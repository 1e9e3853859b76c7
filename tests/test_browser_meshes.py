"""The mesh rover's standalone page in headless Chromium (issue 16: "playback of a mesh rover
shows the body").

Three pages of the same trace, paused at the same time, same camera: the whole rover, the same
scene with only the wheel links (what playback drew before it read meshes), and the terrain
alone.  Pixels that differ from the terrain-only shot are the rover; the body must add a region
to the wheels' one, and the body's colours must be on screen: the STL chassis (URDF green), the
DAE mast (its own magenta) and the fallback antenna (the missing mesh's cyan, drawn as its
collision cylinder).  Chromium is driven as in tests/test_browser.py (same flags, no network).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from rover_sim import playback
from rover_sim.trace import read_trace

from .conftest import ARTIFACTS
from .test_browser import LIVE_READY, PROBE, browse, needs_chromium
from .test_playback_meshes import WHEELS, mesh_rover_trace

TOL = {
    "differs": 0.12,        # max channel difference that counts as "another pixel"
    "hue": 0.2,             # how far a channel must exceed the others to count as that hue
    "body_region": 800,     # pixels the body (chassis, mast, antenna, bumper) adds, at least
    "colour_region": 40,    # pixels of each body colour, at least
    "stray": 5,             # pixels of a body colour allowed in the wheels-only shot
}

T_SEEK = 0.4  # s into the run


def page(pb, path, keep):
    """The standalone page of ``pb`` with only the links ``keep`` (the rest of the scene as is)."""
    sub = [i for i, lv in enumerate(pb.links) if lv.name in keep]
    links, link_T = pb.links, pb.link_T
    pb.links, pb.link_T = [links[i] for i in sub], link_T[:, sub]
    try:
        vis = playback.StaticVisualizer()
        pb.build_scene(vis)
        pb.animate(vis)
        path.write_text(vis.static_html(title=pb.title()), encoding="utf-8")
    finally:
        pb.links, pb.link_T = links, link_T
    return path


def probe():
    return ("(function () { viewer.animator.pause(); viewer.animator.seek(%r);"
            " viewer.animator.display_progress(%r); viewer.render(); return %s; })()"
            % (T_SEEK, T_SEEK, PROBE))


def hue_pixels(img, rgb, mask):
    """Pixels of ``mask`` whose strong channels (those of the target colour above 0.5) each
    exceed every weak channel by TOL['hue']: the hue survives the flat shading's brightness."""
    strong = np.asarray(rgb) > 0.5
    hi = img[..., strong].min(axis=-1)
    lo = img[..., ~strong].max(axis=-1)
    return int(((hi - lo > TOL["hue"]) & mask).sum())


@pytest.mark.browser
@needs_chromium
@pytest.mark.timeout(240)
def test_mesh_rover_page_shows_the_body(tmp_path):
    trace = mesh_rover_trace(tmp_path / "mesh_rover.npz", duration=0.6)
    pb = playback.Playback(read_trace(trace), trace, warn=lambda m: None)
    every = {lv.name for lv in pb.links}
    shots = {}
    for name, keep in (("full", every), ("wheels", set(WHEELS)), ("terrain", set())):
        html = page(pb, tmp_path / f"{name}.html", keep)
        res = browse(html.as_uri(), tmp_path / f"{name}.png", run_s=1.0, probe=probe())
        assert res["errors"] == [], (name, res["errors"])
        assert [u for u in res["requests"]
                if u != html.as_uri() and not u.startswith("data:")] == []
        assert res["state"]["webgl"] is True
        shots[name] = res
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (tmp_path / "full.png").replace(ARTIFACTS / "playback_mesh_rover.png")
    (tmp_path / "wheels.png").replace(ARTIFACTS / "playback_mesh_rover_wheels_only.png")

    img = {k: v["image"] for k, v in shots.items()}
    assert img["full"].shape == img["wheels"].shape == img["terrain"].shape == (768, 1024, 3)
    # the rover: what differs from the terrain-only shot (the sky's blue is never counted)
    mask = {k: np.abs(img[k] - img["terrain"]).max(axis=2) > TOL["differs"] for k in img}
    rover = {k: int(mask[k].sum()) for k in ("full", "wheels")}
    body_only = int((np.abs(img["full"] - img["wheels"]).max(axis=2) > TOL["differs"]).sum())
    colours = {"chassis (STL)": [0.15, 0.70, 0.20], "mast (DAE)": [0.84, 0.094, 0.80],
               "antenna (fallback)": [0.10, 0.80, 0.85]}
    counts = {k: {c: hue_pixels(img[k], rgb, mask[k]) for c, rgb in colours.items()}
              for k in ("full", "wheels")}
    (ARTIFACTS / "playback_mesh_rover.json").write_text(json.dumps(
        {"rover_pixels": rover, "body_changes": body_only, "hue_pixels": counts,
         "meshes": {k: v["state"]["meshes"] for k, v in shots.items()}}, indent=1))

    assert rover["wheels"] > 0, "the wheels alone are not on screen"
    assert rover["full"] - rover["wheels"] >= TOL["body_region"], (rover, counts)
    assert body_only >= TOL["body_region"], body_only
    for c in colours:
        assert counts["full"][c] >= TOL["colour_region"], (c, counts)
        assert counts["wheels"][c] <= TOL["stray"], (c, counts)
    # the scene holds more meshes with the body than without it
    assert shots["full"]["state"]["meshes"] > shots["wheels"]["state"]["meshes"]


@pytest.mark.browser
@needs_chromium
@pytest.mark.timeout(120)
def test_live_page_shows_the_mesh_body(tmp_path):
    """The same meshes reach the live viewer through meshcat's server (its websocket)."""
    trace = mesh_rover_trace(tmp_path / "mesh_rover.npz", duration=0.6)
    with playback.LivePlayer(trace, warn=lambda m: None) as player:
        res = browse(player.url, tmp_path / "live.png", run_s=2.0, probe=probe(), ready=LIVE_READY)
    assert res["errors"] == []
    n_objects = sum(len(lv.visuals) for lv in player.playback.links)
    assert res["state"]["meshes"] >= n_objects + 1   # + terrain
    img = res["image"]
    green = hue_pixels(img, [0.15, 0.70, 0.20], np.ones(img.shape[:2], bool))
    assert green >= TOL["colour_region"], green
