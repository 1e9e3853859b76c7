"""Playback in a real browser (Debian's headless Chromium) and the live meshcat server.

Chromium is driven over the Chrome DevTools Protocol (``--remote-debugging-port``, a small
client on tornado's websocket, which meshcat already needs): open the page, let it run a couple
of seconds of real time, collect JavaScript errors (``Runtime.exceptionThrown``, console errors,
``Log`` errors) and every network request, read the viewer's state, take a screenshot (kept under
tests/artifacts/).  ``--screenshot`` with ``--virtual-time-budget`` hung in about half the runs
with meshcat's render loop here, so it is not used.  The network is shut off (dead proxy, no
name resolution): the standalone page must load nothing.  The screenshot is compared with one of
meshcat's empty viewer: the scene must cover a good part of the window, with many colours, and
the force arrows (an unlit, known colour) must be on screen.

WebGL: headless Chromium has no GPU here; ``--use-angle=swiftshader --enable-unsafe-swiftshader``
selects the software rasteriser explicitly (the automatic fallback is deprecated).
"""
from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
import umsgpack

from rover_sim import playback

from .conftest import ARTIFACTS
from .test_playback import run_trace

CHROMIUM = "/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else shutil.which("chromium")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install -y chromium; "
                             ".ci/run installs it)")

CHROME_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--window-size=1024,768", "--hide-scrollbars", "--mute-audio", "--remote-allow-origins=*",
]
# no network: every host resolves to nothing and every proxied request goes to a dead port
# (loopback is never proxied, so the live server stays reachable)
OFFLINE_FLAGS = ["--proxy-server=http://127.0.0.1:9",
                 "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1, EXCLUDE localhost"]

# the viewer's state, read in the page after it has run for a while
PROBE = """(function () {
  var out = {meshes: 0, webgl: false, actions: -1, duration: -1, time: -1};
  viewer.scene.traverse(function (o) { if (o.isMesh) out.meshes++; });
  var gl = viewer.renderer.getContext();
  out.webgl = !!gl && !gl.isContextLost();
  out.actions = viewer.animator.actions.length;
  out.duration = viewer.animator.duration;
  out.time = out.actions > 0 ? viewer.animator.actions[0].time : -1;
  return out;
})()"""


# the live page has its scene once the animation (sent after every object) is in
LIVE_READY = "(typeof viewer !== 'undefined' && viewer.animator.actions.length > 0)"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _DevTools:
    """A minimal Chrome DevTools Protocol client over tornado's websocket (one page)."""

    def __init__(self, conn):
        self.conn, self.n, self.events = conn, 0, []

    async def _read(self, timeout):
        msg = await asyncio.wait_for(self.conn.read_message(), timeout)
        if msg is None:
            raise RuntimeError("DevTools connection closed")
        return json.loads(msg)

    async def send(self, method, timeout=60.0, **params):
        self.n += 1
        me = self.n
        await self.conn.write_message(json.dumps({"id": me, "method": method, "params": params}))
        while True:
            d = await self._read(timeout)
            if d.get("id") == me:
                if "error" in d:
                    raise RuntimeError(f"{method}: {d['error']}")
                return d.get("result", {})
            if "method" in d:
                self.events.append(d)

    async def wait_for(self, event, timeout=60.0):
        if any(e["method"] == event for e in self.events):
            return
        deadline = time.monotonic() + timeout
        while True:
            d = await self._read(max(deadline - time.monotonic(), 0.01))
            if "method" in d:
                self.events.append(d)
                if d["method"] == event:
                    return

    async def pump(self, seconds):
        """Collect events for ``seconds`` of real time (the page keeps running)."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            try:
                d = await self._read(left)
            except asyncio.TimeoutError:
                return
            if "method" in d:
                self.events.append(d)

    def errors(self):
        """JavaScript exceptions, console and log errors, and failed loads."""
        out, urls = [], {}
        for e in self.events:
            m, p = e["method"], e.get("params", {})
            if m == "Network.requestWillBeSent":
                urls[p["requestId"]] = p["request"]["url"]
            elif m == "Network.loadingFailed":
                out.append(f"load failed ({p.get('errorText')}): {urls.get(p['requestId'], '?')[:200]}")
            if m == "Runtime.exceptionThrown":
                d = p["exceptionDetails"]
                out.append("exception: " + d.get("exception", {}).get("description", d.get("text", "")))
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console.error: " + " ".join(str(a.get("value", a.get("description", "")))
                                                         for a in p.get("args", [])))
            elif m == "Log.entryAdded" and p["entry"].get("level") == "error":
                if p["entry"].get("url", "").endswith("/favicon.ico"):
                    continue  # the browser asks the live server for an icon it does not have
                out.append(f"log ({p['entry'].get('source')}): {p['entry'].get('text')} "
                           f"{p['entry'].get('url', '')[:200]}")
        return out

    def requests(self):
        return [e["params"]["request"]["url"] for e in self.events
                if e["method"] == "Network.requestWillBeSent"]


async def _browse(url, png_path, run_s, probe, ready=None, ready_timeout=60.0):
    from tornado.websocket import websocket_connect

    port = _free_port()
    with tempfile.TemporaryDirectory(prefix="rs-chrome-") as profile, \
            tempfile.TemporaryFile() as log:
        cmd = [CHROMIUM, *CHROME_FLAGS, *OFFLINE_FLAGS, f"--user-data-dir={profile}",
               f"--remote-debugging-port={port}", "about:blank"]
        proc = subprocess.Popen(cmd, stdout=log, stderr=log, stdin=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            deadline = time.monotonic() + 30
            while True:
                try:
                    with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                        pages = [t for t in json.load(r) if t.get("type") == "page"]
                    if pages:
                        break
                except (urllib.error.URLError, ConnectionError, OSError):
                    pass
                if proc.poll() is not None or time.monotonic() > deadline:
                    log.seek(0)
                    raise RuntimeError(f"chromium did not start (rc={proc.poll()}): "
                                       f"{log.read()[-2000:].decode(errors='replace')}")
                await asyncio.sleep(0.2)
            conn = await websocket_connect(pages[0]["webSocketDebuggerUrl"],
                                           max_message_size=256 * 1024 * 1024)
            try:
                dt = _DevTools(conn)
                for domain in ("Page", "Runtime", "Log", "Network"):
                    await dt.send(f"{domain}.enable")
                await dt.send("Emulation.setDeviceMetricsOverride", width=1024, height=768,
                              deviceScaleFactor=1, mobile=False)
                await dt.send("Page.navigate", url=url)
                await dt.wait_for("Page.loadEventFired")
                await dt.pump(run_s)
                # a live page gets its scene over the websocket: on a loaded machine it can take
                # longer than run_s, so wait (bounded) until the page says it is ready
                deadline = time.monotonic() + ready_timeout
                while ready and time.monotonic() < deadline:
                    res = await dt.send("Runtime.evaluate", expression=ready, returnByValue=True)
                    if res.get("result", {}).get("value") is True:
                        break
                    await dt.pump(0.25)
                state = None
                if probe:
                    res = await dt.send("Runtime.evaluate", expression=probe, returnByValue=True)
                    if "exceptionDetails" in res:
                        raise AssertionError(f"probe failed: {res['exceptionDetails']}")
                    state = res["result"]["value"]
                shot = await dt.send("Page.captureScreenshot", format="png")
                with open(png_path, "wb") as fh:
                    fh.write(base64.b64decode(shot["data"]))
                return {"state": state, "errors": dt.errors(), "requests": dt.requests()}
            finally:
                conn.close()
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)  # the browser and its child processes
            proc.wait(10)


def seek_probe(t, wheel):
    """Pause the animation at ``t`` s (the timeline's scrubber does the same), render, and read
    the viewer's state, the chassis node's position and one force arrow's animated nodes."""
    return ("(function () { viewer.animator.pause(); viewer.animator.seek(%r);"
            " viewer.animator.display_progress(%r); viewer.render(); var s = %s;"
            " var find = function (p) { return viewer.scene_tree.find(p).object; };"
            " s.chassis = find(['meshcat', 'rover', 'chassis']).position.toArray();"
            " var a = ['meshcat', 'forces', %s];"
            " s.arrow = {visible: find(a).visible, origin: find(a).position.toArray(),"
            "  shaft: find(a.concat(['shaft'])).scale.toArray(),"
            "  head: find(a.concat(['head'])).scale.toArray()};"
            " return s; })()" % (float(t), float(t), PROBE, json.dumps(wheel)))


def check_frame(state, pb, f):
    """The browser's animated nodes at key frame f equal what playback computed for it."""
    k = pb.sampling.indices[f]
    np.testing.assert_allclose(state["chassis"], pb.q[k][:3], atol=1e-4)
    origin, d, L, _ = pb.arrows()
    T, shaft, head, _ = pb._arrow_pose(origin[f, 0], d[f, 0], L[f, 0])
    a = state["arrow"]
    assert a["visible"] == bool(L[f, 0] > 1e-4)
    np.testing.assert_allclose(a["origin"], origin[f, 0], atol=1e-4)
    np.testing.assert_allclose(a["shaft"], [1.0, shaft, 1.0], rtol=1e-5)
    np.testing.assert_allclose(a["head"], [head] * 3, rtol=1e-5)


def browse(url, png_path, run_s=2.5, probe=PROBE, ready=None):
    """Open ``url`` in headless Chromium, let it run ``run_s`` s (real time), read the probe,
    take a screenshot; returns state, JavaScript errors and every request the page made."""
    out = asyncio.run(_browse(url, str(png_path), run_s, probe, ready))
    import matplotlib.image as mpimg
    out["image"] = mpimg.imread(str(png_path))[..., :3]
    return out


ARROW_RGB = np.array([(playback.ARROW_COLOR >> s & 0xFF) / 255 for s in (16, 8, 0)])


def arrow_pixels(img) -> int:
    return int((np.linalg.norm(img - ARROW_RGB, axis=2) < 0.15).sum())


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("browser")
    trace = run_trace(d / "rover.npz", duration=3.0)
    html_path = d / "rover.html"
    info = playback.export_html(trace, html_path)
    return trace, html_path, info


# ------------------------------------------------------------------------------ static page
@pytest.mark.browser
@needs_chromium
@pytest.mark.timeout(180)
def test_standalone_page_renders_the_scene_without_errors(run, tmp_path):
    trace, html_path, info = run
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    shot_png = ARTIFACTS / "playback_rocker_bogie.png"
    tr = playback.read_trace(trace)
    pb = playback.Playback(tr, trace)
    f = pb.sampling.n_frames // 2
    t_seek = pb.sampling.frames[f] / pb.sampling.fps
    res = browse(html_path.as_uri(), shot_png, run_s=1.5, probe=seek_probe(t_seek, pb.wheel_names[0]))
    (ARTIFACTS / "playback_probe.json").write_text(json.dumps(
        {k: v for k, v in res.items() if k != "image"}, indent=1))
    assert res["errors"] == []
    # self-contained: nothing loaded but the page itself and inline data: URLs (dat.gui's icons)
    assert [u for u in res["requests"] if u != html_path.as_uri()
            and not u.startswith("data:")] == []
    state = res["state"]
    assert state["webgl"] is True
    n_visuals = sum(len(lv.visuals) for lv in pb.links)
    assert state["meshes"] >= n_visuals + 1 + 2 * len(pb.wheel_names)  # rover, terrain, arrows
    assert state["actions"] == len(pb.links) + 3 * len(pb.wheel_names) + 1  # + camera
    assert state["duration"] == pytest.approx(info.duration, rel=1e-3)
    assert state["time"] == pytest.approx(t_seek)
    check_frame(state, pb, f)  # the browser's animation is the trace at that time

    shot = res["image"]
    empty_html = tmp_path / "empty.html"
    empty_html.write_text(playback.StaticVisualizer().static_html(), encoding="utf-8")
    empty = browse(empty_html.as_uri(), tmp_path / "empty.png", run_s=0.5, probe=None)
    assert empty["errors"] == []
    empty = empty["image"]
    assert shot.shape == empty.shape == (768, 1024, 3)
    differs = np.abs(shot - empty).max(axis=2) > 0.1
    assert differs.mean() > 0.2, f"only {differs.mean():.1%} of the window shows the scene"
    colours = np.unique((shot * 31).round().astype(int).reshape(-1, 3), axis=0)
    assert len(colours) > 50, f"only {len(colours)} colours"
    assert arrow_pixels(shot) > 30, "force arrows not on screen"


@pytest.mark.browser
@needs_chromium
@pytest.mark.timeout(120)
def test_error_capture_sees_javascript_errors(tmp_path):
    """The error capture is not vacuous: a page that throws and logs an error is reported."""
    page = playback.StaticVisualizer().static_html()
    page = page.replace("</body>", "<script>console.error('bad thing'); "
                                   "setTimeout(function () { null.x; }, 10);</script></body>")
    p = tmp_path / "broken.html"
    p.write_text(page, encoding="utf-8")
    res = browse(p.as_uri(), tmp_path / "broken.png", run_s=0.5, probe=None)
    assert any("bad thing" in e for e in res["errors"]), res["errors"]
    assert any(e.startswith("exception: TypeError") for e in res["errors"]), res["errors"]


# ------------------------------------------------------------------------------ live server
async def _scene_messages(ws_url, want_paths, timeout=20.0):
    from tornado.websocket import websocket_connect

    conn = await asyncio.wait_for(websocket_connect(ws_url), timeout)
    seen, got_animation, deadline = set(), False, time.monotonic() + timeout
    try:
        while not (got_animation and want_paths <= seen):
            left = deadline - time.monotonic()
            if left <= 0:
                break
            msg = await asyncio.wait_for(conn.read_message(), left)
            if msg is None:
                break
            cmd = umsgpack.unpackb(msg)
            if cmd["type"] == "set_object":
                seen.add(cmd["path"])
            elif cmd["type"] == "set_animation":
                got_animation = True
    finally:
        conn.close()
    return seen, got_animation


@pytest.mark.timeout(60)
def test_live_server_serves_the_scene_and_shuts_down(run):
    trace, _, _ = run
    t0 = time.monotonic()
    with playback.LivePlayer(trace) as player:
        url = player.url
        assert re.match(r"^http://127\.0\.0\.1:\d+/static/$", url)
        page = urllib.request.urlopen(url, timeout=10).read().decode("utf-8")
        assert "MeshCat.Viewer" in page and "main.min.js" in page
        js = urllib.request.urlopen(url + "main.min.js", timeout=10).read()
        assert len(js) > 100_000
        want = {f"/meshcat/{lv.node}/{v.name}" for lv in player.playback.links for v in lv.visuals}
        want |= {"/meshcat/terrain", "/meshcat/path"}
        ws_url = "ws://" + url.split("//", 1)[1].split("/", 1)[0] + "/"
        seen, got_animation = asyncio.run(_scene_messages(ws_url, want))
        assert got_animation and want <= seen, sorted(want - seen)
        proc = player.server_proc
    assert proc.poll() is not None, "meshcat server still running after close()"
    with pytest.raises((urllib.error.URLError, ConnectionError, OSError)):
        urllib.request.urlopen(url, timeout=3)
    assert time.monotonic() - t0 < 45


@pytest.mark.timeout(60)
def test_play_live_prints_the_url_and_returns(run, monkeypatch):
    trace, _, _ = run
    out = io.StringIO()
    url = playback.play_live(trace, hold=0.3, out=out)
    assert url in out.getvalue() and "frames" in out.getvalue()
    with pytest.raises((urllib.error.URLError, ConnectionError, OSError)):
        urllib.request.urlopen(url, timeout=3)

    # hold=True ends on Ctrl-C, and shuts the server down too
    def interrupt(_):
        raise KeyboardInterrupt

    monkeypatch.setattr(playback, "_sleep", interrupt)
    out = io.StringIO()
    url = playback.play_live(trace, hold=True, out=out)
    assert url in out.getvalue()
    with pytest.raises((urllib.error.URLError, ConnectionError, OSError)):
        urllib.request.urlopen(url, timeout=3)


@pytest.mark.browser
@needs_chromium
@pytest.mark.timeout(120)
def test_live_page_renders_in_chromium(run, tmp_path):
    """The live page (meshcat's viewer fed over its websocket) draws the scene too."""
    trace, _, _ = run
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with playback.LivePlayer(trace) as player:
        pb = player.playback
        f = pb.sampling.n_frames // 2
        probe = seek_probe(pb.sampling.frames[f] / pb.sampling.fps, pb.wheel_names[0])
        res = browse(player.url, ARTIFACTS / "playback_live.png", probe=probe, ready=LIVE_READY)
    assert res["errors"] == []
    assert res["state"]["actions"] == len(pb.links) + 3 * len(pb.wheel_names) + 1
    check_frame(res["state"], pb, f)
    server = player.url.rsplit("/static/", 1)[0]
    assert all(u.startswith((server, "data:")) for u in res["requests"]), res["requests"]
    assert arrow_pixels(res["image"]) > 30


@pytest.mark.timeout(60)
def test_play_live_process_stops_its_server_on_sigterm(run):
    """As `rover-sim play` runs it: a process holding the server, ended by `kill`."""
    import sys

    from .conftest import ROOT

    trace, _, _ = run
    code = ("import sys; from rover_sim import playback; "
            "playback.play_live(sys.argv[1], hold=True); print('stopped', flush=True)")
    # a tag in the environment, which the meshcat server process it starts inherits: after the
    # kill no process may carry it (an orphaned server would).  Asking the URL instead is not
    # enough when tests run in parallel: another worker's server may take the freed port at once.
    tag = f"rover-sim-sigterm-{os.getpid()}-{time.monotonic_ns()}"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               ROVER_SIM_TEST_TAG=tag)
    proc = subprocess.Popen([sys.executable, "-c", code, trace], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=str(ROOT))
    try:
        line = proc.stdout.readline()
        m = re.search(r"(http://127\.0\.0\.1:\d+/static/)", line)
        assert m, line + proc.stderr.read() if proc.poll() is not None else line
        url = m.group(1)
        assert "MeshCat" in urllib.request.urlopen(url, timeout=10).read().decode("utf-8")
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "stopped" in out
    if os.path.isdir("/proc/self"):
        deadline = time.monotonic() + 5.0
        while _tagged_processes(tag) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _tagged_processes(tag) == []
    else:
        with pytest.raises((urllib.error.URLError, ConnectionError, OSError)):
            urllib.request.urlopen(url, timeout=3)


def _tagged_processes(tag: str) -> list[int]:
    """PIDs of the live processes whose environment holds ROVER_SIM_TEST_TAG=tag (Linux /proc)."""
    needle = f"ROVER_SIM_TEST_TAG={tag}".encode()
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as fh:
                env = fh.read().split(b"\0")
            with open(f"/proc/{d}/stat", "rb") as fh:
                zombie = fh.read().rsplit(b")", 1)[1].split()[0] == b"Z"
        except OSError:             # gone, or not ours to read
            continue
        if needle in env and not zombie:
            pids.append(int(d))
    return pids
