"""Faults and hostile input (issue 17): nothing lost, nothing left behind, no traceback, no
orphaned process.

One test (or one parametrised family) per bullet of the issue's "Why" list, and per subcommand
that writes a file.  Each checks the exit code, exactly one stderr line without a traceback,
that no file (temporary or final) is left behind, and that a file already at the output path is
intact.  Most go through ``rover_sim.cli.main`` in process; signals go through real processes.
"""
from __future__ import annotations

import errno
import json
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from rover_sim import fileio
from rover_sim.cli import main
from tests.cli_helpers import run_cli as cli, subprocess_env as _env
from rover_sim.trace import TraceError, read_trace

ROOT = pathlib.Path(__file__).resolve().parent.parent
TESTBED = ROOT / "scenarios" / "single_wheel_slip_sweep.toml"
FLAT = ROOT / "scenarios" / "rocker_bogie_flat_sand.toml"
TESTBED_URDF = ROOT / "models" / "urdf" / "single_wheel_testbed.urdf"
SHORT = ("--set", "sim.duration=0.05")
OLD = b"the output of an earlier run"

TOL = {
    "stats_rel": 1e-9,        # streaming summary vs the same figures from the trace arrays
    "stats_abs": 1e-12,       # (floor for figures that are zero)
    "workers_gone_s": 10.0,   # a killed sweep's workers are gone within this
    "signal_rc_wait_s": 120.0,  # a signalled process exits within this
}


# ---------------------------------------------------------------------------------- helpers

def one_line(err: str) -> str:
    """The one stderr line of a failed command: no traceback, no second line."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("rover-sim: ") and "Traceback" not in err, err
    return lines[0]


def leftovers(d: pathlib.Path) -> list[str]:
    """Temporary files of any write, old style (.tmp-) or ours."""
    return sorted(p.name for p in d.iterdir() if fileio.TMP_MARK in p.name or p.name.startswith(".tmp-"))



@pytest.fixture
def no_simulation(monkeypatch):
    """Fail if a step is taken: the checks under test come before the simulation."""
    from rover_sim import simulator

    def advance(self, *a, **k):
        raise AssertionError("the simulation started before the output was checked")

    monkeypatch.setattr(simulator.Simulator, "advance", advance)


@pytest.fixture(scope="module")
def good_trace(tmp_path_factory) -> pathlib.Path:
    out = tmp_path_factory.mktemp("trace") / "good.npz"
    assert main(["run", str(TESTBED), *SHORT, "-o", str(out)]) == 0
    return out


def _channels(path):
    tr = read_trace(path)
    return {k: v for k, v in tr.items() if k != "meta"}, tr["meta"]


def _save_raw(path, arrays, meta):
    with open(path, "wb") as fh:
        m = meta if isinstance(meta, np.ndarray) else np.array(
            meta if isinstance(meta, str) else json.dumps(meta))
        np.savez(fh, **arrays, meta=m)


# every subcommand that writes a file: argv with OUT standing for the output path
def _writers(trace):
    return {
        "run": ["run", TESTBED, *SHORT, "-o", "OUT"],
        "sweep": ["sweep", TESTBED, "--slips", "0.2", "--set", "testbed.max_time=0.6",
                  "--set", "testbed.min_time=0.5", "-o", "OUT"],
        "sweep-plot": ["sweep", TESTBED, "--slips", "0.2", "--set", "testbed.max_time=0.6",
                       "--set", "testbed.min_time=0.5", "--plot", "OUT"],
        "wheel": ["wheel", "--soil", "dry_sand", "--radius", "0.15", "--width", "0.1",
                  "--load", "150", "--slip", "0.2", "-o", "OUT"],
        "plot": ["plot", trace, "-o", "OUT"],
        "play-html": ["play", trace, "--html", "OUT"],
    }


WRITERS = ["run", "sweep", "sweep-plot", "wheel", "plot", "play-html"]


def _argv(name, trace, out):
    return [out if a == "OUT" else a for a in _writers(trace)[name]]


# ------------------------------------------ Why 1: a finished run thrown away at the write
@pytest.mark.parametrize("name", WRITERS)
def test_output_a_directory_is_refused_before_the_work(name, good_trace, tmp_path, capsys,
                                                      no_simulation):
    rc, _, err = cli(capsys, *_argv(name, good_trace, tmp_path))
    assert rc == 2
    line = one_line(err)
    assert str(tmp_path) in line and "is a directory" in line
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("name", WRITERS)
def test_output_under_a_file_is_refused_before_the_work(name, good_trace, tmp_path, capsys,
                                                       no_simulation):
    blocker = tmp_path / "file"
    blocker.write_bytes(OLD)
    rc, _, err = cli(capsys, *_argv(name, good_trace, blocker / "out.x"))
    assert rc == 2
    assert "not a directory" in one_line(err)
    assert blocker.read_bytes() == OLD and leftovers(tmp_path) == []


@pytest.mark.parametrize("name", WRITERS)
def test_unwritable_directory_is_refused_before_the_work(name, good_trace, tmp_path, capsys,
                                                        no_simulation, monkeypatch):
    """A directory where no file can be made (EACCES on the probe file: what a read-only
    directory gives a normal user; root passes permission bits, so the refusal is simulated at
    the system call)."""
    out = tmp_path / "out.x"
    out.write_bytes(OLD)
    real_open = os.open

    def deny(path, flags, *a, **k):
        if fileio.TMP_MARK in os.fspath(path) and flags & os.O_CREAT:
            raise PermissionError(errno.EACCES, "Permission denied")
        return real_open(path, flags, *a, **k)

    monkeypatch.setattr(fileio.os, "open", deny)
    rc, _, err = cli(capsys, *_argv(name, good_trace, out))
    assert rc == 2
    assert "not writable" in one_line(err)
    assert out.read_bytes() == OLD and leftovers(tmp_path) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_directory_for_real(tmp_path, capsys, no_simulation):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    try:
        rc, _, err = cli(capsys, "run", TESTBED, *SHORT, "-o", d / "t.npz")
        assert rc == 2 and "not writable" in one_line(err)
    finally:
        d.chmod(0o755)


@pytest.mark.parametrize("name", WRITERS)
def test_full_disk_at_the_write_keeps_the_old_file(name, good_trace, tmp_path, capsys,
                                                   monkeypatch):
    """ENOSPC while the temporary file is flushed: one line, exit 2, the old output intact and
    the temporary file removed."""
    out = tmp_path / "out.x"
    out.write_bytes(OLD)

    def full(p):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(fileio, "_fsync_file", full)
    rc, _, err = cli(capsys, *_argv(name, good_trace, out))
    assert rc == 2
    assert "No space left on device" in one_line(err)
    assert out.read_bytes() == OLD and leftovers(tmp_path) == []


def test_existing_special_file_or_the_input_itself_is_refused(good_trace, tmp_path, capsys,
                                                              no_simulation):
    rc, _, err = cli(capsys, "run", TESTBED, *SHORT, "-o", "/dev/null")
    assert rc == 2 and "not a regular file" in one_line(err)
    copy = tmp_path / "t.npz"
    copy.write_bytes(good_trace.read_bytes())
    rc, _, err = cli(capsys, "plot", copy, "-o", copy)
    assert rc == 2 and "is the input file" in one_line(err)
    assert read_trace(copy)["time"].size > 0


def test_missing_output_directories_are_made(good_trace, tmp_path, capsys):
    """The README's first command writes out/flat_sand.npz on a fresh clone: made at the write."""
    out = tmp_path / "a" / "b" / "t.png"
    rc, _, err = cli(capsys, "plot", good_trace, "-o", out)
    assert rc == 0, err
    assert out.read_bytes()[:4] == b"\x89PNG"


# -------------------------------------------- Why 2: partial temporary files, no SIGTERM handler
_SLOW_WRITE = textwrap.dedent("""
    import sys, time
    import numpy as np
    real = np.savez_compressed
    def slow(fh, **arrays):
        fh.write(b"PK partial")      # the temporary file exists and holds half a trace
        fh.flush()
        time.sleep(60)
        real(fh, **arrays)
    np.savez_compressed = slow
    from rover_sim.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def _run_until_its_temp_file_exists(out: pathlib.Path) -> subprocess.Popen:
    """A ``run -o OUT`` whose write is slowed, returned once its temporary file exists."""
    p = subprocess.Popen([sys.executable, "-c", _SLOW_WRITE, "run", str(TESTBED), *SHORT,
                          "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=_env())
    tmp = pathlib.Path(fileio.temp_name(out, p.pid))
    deadline = time.monotonic() + TOL["signal_rc_wait_s"]
    while not tmp.exists():
        assert p.poll() is None and time.monotonic() < deadline, p.communicate()
        time.sleep(0.05)
    return p


def test_sigterm_during_the_write_leaves_no_temporary_file(tmp_path):
    out = tmp_path / "t.npz"
    out.write_bytes(OLD)
    p = _run_until_its_temp_file_exists(out)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=TOL["signal_rc_wait_s"])
    assert p.returncode == 143, err
    assert err.strip() == "rover-sim: terminated"
    assert out.read_bytes() == OLD and leftovers(tmp_path) == []


def test_sigterm_during_a_run(tmp_path):
    out = tmp_path / "t.npz"
    p = subprocess.Popen([sys.executable, "-m", "rover_sim", "run", str(FLAT), "--set",
                          "sim.duration=100", "-o", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=_env())
    time.sleep(5.0)  # imports, model, some steps
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=TOL["signal_rc_wait_s"])
    assert p.returncode == 143, err
    assert err.strip() == "rover-sim: terminated"
    assert not out.exists() and leftovers(tmp_path) == []


def test_kill_9_during_the_write_then_the_next_write_cleans_up(tmp_path, capsys):
    """A real kill -9 in the middle of the write leaves the (recognisable) temporary file and
    the old output; the next run to the same path removes it and writes the new trace."""
    out = tmp_path / "t.npz"
    out.write_bytes(OLD)
    p = _run_until_its_temp_file_exists(out)
    p.kill()
    p.communicate(timeout=TOL["signal_rc_wait_s"])
    assert leftovers(tmp_path) == [pathlib.Path(fileio.temp_name(out, p.pid)).name] and out.read_bytes() == OLD
    rc, _, err = cli(capsys, "run", TESTBED, *SHORT, "-o", out)
    assert rc == 0, err
    assert leftovers(tmp_path) == [] and read_trace(out)["time"].size > 0


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_orphan_of_a_killed_write_is_removed_by_the_next_write(good_trace, tmp_path, capsys):
    """kill -9 cannot be caught: its temporary file is removed by the next write to the path,
    and only when its PID is dead (a live writer's file is left alone)."""
    out = tmp_path / "t.png"
    dead = pathlib.Path(fileio.temp_name(out, _dead_pid()))
    live = pathlib.Path(fileio.temp_name(out, os.getppid()))
    other = pathlib.Path(fileio.temp_name(tmp_path / "other.png", _dead_pid()))
    for f in (dead, live, other):
        f.write_bytes(b"partial")
    rc, _, err = cli(capsys, "plot", good_trace, "-o", out)
    assert rc == 0, err
    assert not dead.exists() and live.exists() and other.exists()


def test_sweep_with_an_unwritable_csv_writes_no_png(tmp_path, capsys, no_simulation):
    png = tmp_path / "s.png"
    rc, _, err = cli(capsys, "sweep", TESTBED, "--slips", "0.2", "-o", tmp_path, "--plot", png)
    assert rc == 2 and "-o" in one_line(err)
    assert not png.exists() and leftovers(tmp_path) == []


def test_sweep_outputs_are_all_or_nothing(tmp_path, capsys, monkeypatch):
    """The CSV's write fails after the PNG's temporary file is complete: neither appears, the
    old PNG is intact (the renames wait for both)."""
    csv_path, png = tmp_path / "s.csv", tmp_path / "s.png"
    png.write_bytes(OLD)
    real, seen = fileio._fsync_file, []

    def full_at_the_csv(p):
        seen.append((os.path.basename(p), leftovers(tmp_path)))
        if ".s.csv" in p:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(p)

    monkeypatch.setattr(fileio, "_fsync_file", full_at_the_csv)
    rc, _, err = cli(capsys, "sweep", TESTBED, "--slips", "0.2", "--set", "testbed.max_time=0.6",
                     "--set", "testbed.min_time=0.5", "-o", csv_path, "--plot", png)
    assert rc == 2 and "No space left" in one_line(err)
    assert [name.split(fileio.TMP_MARK)[0] for name, _ in seen] == [".s.png", ".s.csv"]
    assert any(".s.png" in n for n in seen[1][1])  # the PNG was complete, waiting for its rename
    assert png.read_bytes() == OLD and not csv_path.exists() and leftovers(tmp_path) == []
    monkeypatch.setattr(fileio, "_fsync_file", real)
    rc, _, err = cli(capsys, "sweep", TESTBED, "--slips", "0.2", "--set", "testbed.max_time=0.6",
                     "--set", "testbed.min_time=0.5", "-o", csv_path, "--plot", png)
    assert rc == 0, err
    assert png.read_bytes()[:4] == b"\x89PNG" and csv_path.read_text().startswith("slip,")


def test_sigterm_between_the_two_renames_waits_for_both(tmp_path, capsys, monkeypatch):
    """SIGTERM right after the PNG's rename: held until the CSV's is done too, then exit 143."""
    csv_path, png = tmp_path / "s.csv", tmp_path / "s.png"
    real, calls = os.replace, []

    def replace(a, b):
        real(a, b)
        calls.append(b)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(fileio.os, "replace", replace)
    rc, _, err = cli(capsys, "sweep", TESTBED, "--slips", "0.2", "--set", "testbed.max_time=0.6",
                     "--set", "testbed.min_time=0.5", "-o", csv_path, "--plot", png)
    assert rc == 143 and err.strip().splitlines()[-1] == "rover-sim: terminated"
    assert "Traceback" not in err
    assert len(calls) == 2 and png.exists() and csv_path.exists() and leftovers(tmp_path) == []


# ---------------------------------------------------- Why 3: a killed sweep orphans its workers
def _children(pid: int) -> list[int]:
    out = []
    for d in pathlib.Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has released its memory


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["KILL", "TERM"])
def test_killed_sweep_parent_takes_its_workers_along(sig, tmp_path):
    out = tmp_path / "s.csv"
    p = subprocess.Popen([sys.executable, "-m", "rover_sim", "sweep", str(TESTBED), "--jobs", "2",
                          "--slips", "0.1,0.2,0.3,0.4", "--set", "testbed.max_time=100",
                          "--set", "testbed.min_time=90", "-o", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    deadline = time.monotonic() + TOL["signal_rc_wait_s"]
    workers: list[int] = []
    while len(workers) < 2:
        assert p.poll() is None and time.monotonic() < deadline, p.communicate()
        time.sleep(0.2)
        workers = _children(p.pid)
    time.sleep(1.0)  # the workers are simulating
    p.send_signal(sig)
    _, err = p.communicate(timeout=TOL["signal_rc_wait_s"])
    t_dead = time.monotonic()
    while any(_alive(w) for w in workers) and time.monotonic() - t_dead < TOL["workers_gone_s"]:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers), workers
    if sig == signal.SIGTERM:
        assert p.returncode == 143 and err.strip() == "rover-sim: terminated", err
    else:
        assert p.returncode == -signal.SIGKILL
    assert not out.exists() and leftovers(tmp_path) == []


# ---------------------------------------------------------------------------- Why 4: memory
def test_trace_too_large_is_refused_before_the_run(tmp_path, capsys, no_simulation):
    out = tmp_path / "t.npz"
    out.write_bytes(OLD)
    rc, _, err = cli(capsys, "run", FLAT, "--set", "sim.duration=1e5", "--set", "record.dt=0.001",
                     "-o", out)
    assert rc == 2
    line = one_line(err)
    assert f"{FLAT}: record:" in line and "GB" in line and "record.every = " in line
    assert out.read_bytes() == OLD and leftovers(tmp_path) == []


def test_the_every_it_proposes_fits_and_the_one_below_does_not(capsys):
    """The record.every of the refusal is the smallest that fits record.max_bytes (checked
    against run.trace_bytes, the size TraceRecorder allocates, counted here independently)."""
    from rover_sim.run import TraceRecorder, trace_bytes
    from rover_sim.scenario import build, load_scenario

    limit = 2e6
    scn = load_scenario(TESTBED, ["sim.duration=20", "record.dt=0.001", f"record.max_bytes={limit}"])
    r = build(scn)
    rc, _, err = cli(capsys, "run", TESTBED, "--set", "sim.duration=20", "--set", "record.dt=0.001",
                     "--set", f"record.max_bytes={limit}", "-o", "/tmp/never-written.npz")
    assert rc == 2
    every = int(one_line(err).split("record.every = ")[1].split()[0])
    assert trace_bytes(r, every) <= limit < trace_bytes(r, every - 1)
    rec = TraceRecorder(every)  # what the recorder allocates is what trace_bytes counts
    rec.start(r.with_steps(r.n_steps, every), r.sim.create_data())
    assert sum(a.nbytes for a in rec.ch.values()) == trace_bytes(r, every)


def test_no_trace_holds_no_trace(tmp_path, capsys, monkeypatch):
    """--no-trace never makes a TraceRecorder, so a 1e5 s run at every step starts (and is
    interrupted here after a few steps)."""
    from rover_sim import run as run_mod, simulator

    def refuse(self, *a, **k):
        raise AssertionError("a trace was allocated")

    monkeypatch.setattr(run_mod.TraceRecorder, "start", refuse)
    real, calls = simulator.Simulator.advance, {"n": 0}

    def advance(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 200:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(simulator.Simulator, "advance", advance)
    rc, _, err = cli(capsys, "run", FLAT, "--set", "sim.duration=1e5", "--set", "record.dt=0.001",
                     "--no-trace")
    assert rc == 130 and one_line(err) == "rover-sim: interrupted"


def test_streaming_summary_equals_the_trace(capsys):
    """RunStats (what the summary prints, no trace held) against the same figures computed
    with NumPy from a TraceRecorder trace of the same run."""
    from rover_sim.run import RunStats, TraceRecorder, run
    from rover_sim.scenario import build, load_scenario

    for path, sets in ((FLAT, ["sim.duration=0.3"]), (TESTBED, ["sim.duration=0.2"])):
        r = build(load_scenario(path, sets))
        st, rec = RunStats(), TraceRecorder()
        run(r, [st, rec])
        tr = rec.result()
        ch, n = tr.channels, tr.channels["time"].size
        assert st.i == n
        late = np.arange(n) >= int(np.ceil(0.1 * (n - 1) - 1e-9))
        rig = np.arange(n) >= int(np.ceil(0.75 * (n - 1) - 1e-9))
        p = ch["base_position"]
        close = dict(rel=TOL["stats_rel"], abs=TOL["stats_abs"])
        assert st.path == pytest.approx(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum(), **close)
        assert st.p_last - st.p_first == pytest.approx(p[-1] - p[0], **close)
        assert st.max_sinkage == pytest.approx(ch["wheel_sinkage"].max(axis=0), **close)
        on = ch["wheel_in_contact"] & late[:, None]
        assert st.mean_slip == pytest.approx(ch["wheel_slip"][on].mean(), **close)
        for key, arr in (("slip", ch["wheel_slip"]), ("F_t", ch["wheel_force"][..., 0]),
                         ("F_n", ch["wheel_force"][..., 2]), ("torque", ch["wheel_torque"])):
            assert st.late_mean(key) == pytest.approx(arr[late].mean(axis=0), **close), key
        assert st.energy_J == pytest.approx(tr.energy_J, **close)
        work = 0.0
        for i, name in enumerate(tr.row_names):
            if name.startswith("velocity:"):
                P = ch["row_force"][:, i] * ch["v"][:, r.sim.model.iv(name.split(":", 1)[1])]
                work += np.sum(np.maximum(P[:-1], 0.0) * np.diff(ch["time"]))
                assert st.rig_mean(name) == pytest.approx(ch["row_force"][rig, i].mean(), **close)
        assert st.row_work_J == pytest.approx(work, **close)
        assert (r.rig is not None) == (work > 0.0)


@pytest.mark.parametrize("make", ["devzero", "fifo", "directory", "big"])
@pytest.mark.parametrize("where", ["scenario", "soil", "urdf", "heightmap"])
def test_inputs_must_be_bounded_regular_files(where, make, tmp_path, monkeypatch):
    """/dev/zero (endless), a FIFO (blocks), a directory, a file above the read limit: exit 2,
    one line naming the file and the field; in a real process with a timeout (a hang fails)."""
    bad = {"devzero": "/dev/zero", "directory": str(tmp_path / "d")}.get(make)
    if make == "directory":
        os.mkdir(bad)
    elif make == "fifo":
        bad = str(tmp_path / "fifo")
        os.mkfifo(bad)
    elif make == "big":
        bad = str(tmp_path / {"scenario": "s.toml", "soil": "soil.toml", "urdf": "r.urdf",
                              "heightmap": "h.npy"}[where])
        with open(bad, "wb") as fh:
            fh.write(b"# " + b"x" * 5000 + b"\n")
    env = _env()
    if make == "big":
        env[fileio.ENV_MAX] = "4096"
    scenario = tmp_path / "scn.toml"
    body = TESTBED.read_text().replace('"../models/urdf/', f'"{ROOT}/models/urdf/')
    field = {"scenario": "file", "soil": "soil.file", "urdf": "model.urdf",
             "heightmap": "terrain.file"}[where]
    if where == "soil":
        body = body.replace('preset = "azimi_2013"', f'file = "{bad}"')
    elif where == "urdf":
        body = body.replace(f'"{ROOT}/models/urdf/single_wheel_testbed.urdf"', f'"{bad}"')
    elif where == "heightmap":
        body = body.replace('kind = "flat"', f'kind = "heightmap"\nfile = "{bad}"\nspacing = 0.05')
    scenario.write_text(body)
    target = bad if where == "scenario" else scenario
    if where == "scenario" and make == "big":
        env[fileio.ENV_MAX] = "4096"
    p = subprocess.run([sys.executable, "-m", "rover_sim", "check", str(target)],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2, p.stderr
    line = one_line(p.stderr)
    assert f"{field}:" in line and bad in line, line
    what = {"devzero": "character device", "fifo": "FIFO", "directory": "directory",
            "big": "too large"}[make]
    assert what in line and "not found" not in line, line


# ---------------------------------------------------------------------- Why 5: tracebacks
def _urdf_variant(tmp_path, old: str, new: str) -> pathlib.Path:
    """The rig's URDF with the last ``old`` (the wheel's, for its collision) replaced."""
    text = TESTBED_URDF.read_text()
    i = text.rindex(old)
    p = tmp_path / "rig.urdf"
    p.write_text(text[:i] + new + text[i + len(old):])
    return p


WHEEL_COLLISION = '<collision>'  # the wheel's is the last collision element of the rig


def _wheel_cylinder(tmp_path) -> tuple[str, str]:
    """The wheel's collision cylinder element, and its radius text."""
    import re

    text = TESTBED_URDF.read_text()
    tail = text[text.rindex(WHEEL_COLLISION):]
    m = re.search(r'<cylinder\s+radius="([^"]+)"\s+length="([^"]+)"\s*/>', tail)
    assert m, "the rig's wheel cylinder"
    return m.group(0), m.group(1)


@pytest.mark.parametrize("case", ["radius_text", "radius_missing", "no_child"])
def test_malformed_urdf_is_one_line(case, tmp_path, capsys):
    cyl, radius = _wheel_cylinder(tmp_path)
    if case == "no_child":
        import re

        text = TESTBED_URDF.read_text()
        child = re.search(r'<child\s+link="[^"]+"\s*/>', text).group(0)
        urdf = _urdf_variant(tmp_path, child, "")
    else:
        new = cyl.replace(f'radius="{radius}"', 'radius="abc"' if case == "radius_text" else "")
        urdf = _urdf_variant(tmp_path, cyl, new)
    rc, _, err = cli(capsys, "check", TESTBED, "--set", f'model.urdf="{urdf}"')
    assert rc == 2
    line = one_line(err)
    assert f"{TESTBED}: model.urdf: {urdf}" in line


@pytest.mark.parametrize("value", ["0", "-0.1", "nan"])
@pytest.mark.parametrize("what", ["radius", "length"])
def test_bad_wheel_size_in_the_urdf_names_the_field(what, value, tmp_path, capsys):
    """Not "diverged, try a smaller sim.dt": the URDF's cylinder, by link."""
    cyl, radius = _wheel_cylinder(tmp_path)
    import re

    old = re.search(f'{what}="([^"]+)"', cyl).group(0)
    urdf = _urdf_variant(tmp_path, cyl, cyl.replace(old, f'{what}="{value}"'))
    rc, _, err = cli(capsys, "run", TESTBED, *SHORT, "--set", f'model.urdf="{urdf}"', "--no-trace")
    assert rc == 2
    line = one_line(err)
    assert "model.urdf" in line and "wheel" in line
    assert what in line or (what == "length" and "width" in line)  # the URDF's word or ours
    assert "sim.dt" not in line


@pytest.mark.parametrize("value", ["0.0", "-0.1", "nan"])
@pytest.mark.parametrize("key", ["model.wheel_radius", "model.wheel_width"])
def test_bad_wheel_size_in_the_scenario_names_the_key(key, value, capsys, no_simulation):
    rc, _, err = cli(capsys, "run", TESTBED, "--set", f"{key}={value}", "--no-trace")
    assert rc == 2
    line = one_line(err)
    assert f"{TESTBED}: {key}:" in line and "sim.dt" not in line


def test_soil_file_not_utf8(tmp_path, capsys, no_simulation):
    soil = tmp_path / "soil.toml"
    soil.write_bytes(b"n = 1.0\nname = \"sable \xe9\"\n")
    scn = tmp_path / "scn.toml"
    scn.write_text(TESTBED.read_text().replace('"../models/urdf/', f'"{ROOT}/models/urdf/')
                   .replace('preset = "azimi_2013"', f'file = "{soil}"'))
    rc, _, err = cli(capsys, "run", scn, "--no-trace")
    assert rc == 2
    line = one_line(err)
    assert "soil.file" in line and "UTF-8" in line and str(soil) in line
    rc, _, err = cli(capsys, "wheel", "--soil", soil, "--radius", "0.1", "--width", "0.1",
                     "--load", "10", "--slip", "0.1")
    assert rc == 2 and "UTF-8" in one_line(err)


def _bad_traces(good: pathlib.Path, d: pathlib.Path) -> dict[str, pathlib.Path]:
    ch, meta = _channels(good)
    out = {}

    def save(name, **changes):
        arrays = {k: v for k, v in ch.items()}
        m = changes.pop("meta", meta)
        for k, v in changes.items():
            if v is None:
                arrays.pop(k)
            else:
                arrays[k] = v
        p = d / f"{name}.npz"
        _save_raw(p, arrays, m)
        out[name] = p

    n = ch["time"].size
    save("meta_list", meta=json.dumps([1, 2]))
    save("meta_2d", meta=np.array([json.dumps(meta)] * 2))
    save("time_0d", time=np.array(0.5))
    save("time_strings", time=np.array([f"{t}" for t in ch["time"]]))
    save("names_0d", wheel_names=np.array("wheel"))
    save("names_numbers", wheel_names=np.arange(len(ch["wheel_names"])))
    save("zero_length", **{k: v[:0] for k, v in ch.items() if v.ndim and v.shape[0] == n
                           and k != "wheel_names"})
    save("short_row_force", row_force=ch["row_force"][:, :-1])
    save("reversed_time", time=ch["time"][::-1].copy())
    save("constant_time", time=np.zeros(n))
    save("complex_q", q=ch["q"] + 1j)
    save("inf_effort", joint_effort=np.where(np.arange(n)[:, None] == 3, np.inf, ch["joint_effort"]))
    save("bool_force", wheel_force=ch["wheel_force"] > 0)
    save("contact_floats", wheel_in_contact=ch["wheel_in_contact"].astype(float))
    npy = d / "array_renamed.npz"
    np.save(open(npy, "wb"), ch["q"])
    out["npy_renamed"] = npy
    return out


BAD_TRACES = ["meta_list", "meta_2d", "time_0d", "time_strings", "names_0d", "names_numbers",
              "zero_length", "short_row_force", "reversed_time", "constant_time", "complex_q",
              "inf_effort", "bool_force", "contact_floats", "npy_renamed"]


@pytest.mark.parametrize("case", BAD_TRACES)
def test_bad_traces_exit_2_in_every_reader(case, good_trace, tmp_path, capsys):
    """plot, play --html and compare (either side): exit 2 with one line naming the file; compare
    never exits 1 (its 'differences found') on an unreadable input."""
    bad = _bad_traces(good_trace, tmp_path)[case]
    old = tmp_path / "old.png"
    old.write_bytes(OLD)
    for argv in (["plot", bad, "-o", old], ["play", bad, "--html", old],
                 ["compare", bad, good_trace], ["compare", good_trace, bad]):
        rc, out, err = cli(capsys, *argv)
        assert rc == 2, (argv, err)
        assert str(bad) in one_line(err)
    assert old.read_bytes() == OLD and leftovers(tmp_path) == []
    with pytest.raises(TraceError):
        read_trace(bad)


def test_compare_crash_is_not_a_difference(good_trace, capsys, monkeypatch):
    """An unexpected exception inside compare is exit 2, never 1 (a CI would read a regression)."""
    from rover_sim import testing

    def boom(*a, **k):
        raise IndexError("index 7 is out of bounds")

    monkeypatch.setattr(testing, "compare_traces", boom)
    rc, _, err = cli(capsys, "compare", good_trace, good_trace)
    assert rc == 2 and "cannot be compared" in one_line(err)


def test_internal_error_is_one_line_exit_1(capsys, monkeypatch):
    from rover_sim import cli as cli_mod

    def boom(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli_mod, "cmd_laws", boom)  # make_parser binds it at each main()
    rc, _, err = cli(capsys, "laws")
    assert rc == 1
    assert one_line(err).startswith("rover-sim: internal error: ZeroDivisionError: a bug")


# --------------------------------------------------------------- Why 6: bad input accepted
@pytest.mark.parametrize("sets", [["commands[0].limit=nan"], ["commands[0].gain=nan"],
                                  ["sim.gravity=nan"], ["initial.sink=nan"]])
def test_nan_scenario_values_are_refused(sets, capsys, no_simulation):
    key = sets[0].split("=")[0]
    rc, _, err = cli(capsys, "run", FLAT, *[a for s in sets for a in ("--set", s)], "--no-trace")
    assert rc == 2
    assert f"{FLAT}: {key}: " in one_line(err) and "nan" in err


@pytest.mark.parametrize("sets,field", [
    (["sim.dt=5e-324"], "sim.dt"),
    (["record.dt=1e308"], "record.dt"),
    (["testbed.max_time=1e308"], "testbed.max_time"),
    (["testbed.window=1e300"], "testbed.window"),
])
def test_step_counts_that_cannot_be_counted(sets, field, capsys, no_simulation):
    """A span of more than 1e15 steps (or an infinite one: 0.02 / 5e-324) names its key; it used
    to be an OverflowError."""
    for cmd in ("run", "sweep"):
        rc, _, err = cli(capsys, cmd, TESTBED, *[a for s in sets for a in ("--set", s)])
        assert rc == 2
        assert f"{TESTBED}: {field}: " in one_line(err) and "steps" in err


def test_limit_inf_is_still_allowed():
    from rover_sim.scenario import load_scenario

    assert load_scenario(FLAT, ["commands[0].limit=inf"]).commands[0].limit == np.inf


@pytest.mark.parametrize("argv", [["sweep", TESTBED, "--jobs", "-3"],
                                  ["wheel", "--soil", "dry_sand", "--radius", "0.1", "--width",
                                   "0.1", "--load", "10", "--slip", "0.1", "--jobs", "-3"]])
def test_negative_jobs(argv, capsys, no_simulation):
    rc, _, err = cli(capsys, *argv)
    assert rc == 2 and "--jobs" in one_line(err) and "-3" in err


@pytest.mark.parametrize("kind", ["complex", "strings", "structured", "1-d"])
def test_bad_height_maps(kind, tmp_path, capsys, no_simulation):
    Z = np.zeros((8, 8))
    arr = {"complex": Z + 1j, "strings": Z.astype(str),
           "structured": np.zeros((8, 8), dtype=[("a", float), ("b", float)]),
           "1-d": np.zeros(64)}[kind]
    f = tmp_path / "h.npy"
    np.save(f, arr)
    rc, _, err = cli(capsys, "run", FLAT, "--set", 'terrain.kind="heightmap"', "--set",
                     f'terrain.file="{f}"', "--set", "terrain.spacing=0.1", "--no-trace")
    assert rc == 2
    line = one_line(err)
    assert f"{FLAT}: terrain.file: {f}" in line
    if kind == "complex":
        assert "complex" in line


# ------------------------------------------------------------------ Why 7: unclear messages
def test_wheel_gravity_nan_names_the_option(capsys):
    rc, _, err = cli(capsys, "wheel", "--soil", "dry_sand", "--radius", "0.1", "--width", "0.1",
                     "--load", "10", "--slip", "0.1", "--gravity", "nan")
    assert rc == 2
    line = one_line(err)
    assert "--gravity" in line and "sim.gravity" not in line


def test_wheel_option_errors_name_options(capsys):
    rc, _, err = cli(capsys, "wheel", "--law", "coulomb", "--soil", "dry_sand", "--radius", "0.1",
                     "--width", "0.1", "--load", "10", "--slip", "0.1", "--gravity", "2000")
    assert rc == 2 and "--gravity" in one_line(err) and "sim.gravity" not in err


# ------------------------------------------------------- Why 8: implausible, without a word
@pytest.mark.parametrize("sets,word", [
    (["sim.gravity=1000"], "sim.gravity"),
    (["model.wheel_radius=125"], "radius"),
    (["initial.sink=0.9"], "initial.sink"),
    (["sim.dt=1e-12"], "steps"),
])
def test_implausible_values_warn_once(sets, word, capsys):
    rc, out, err = cli(capsys, "check", TESTBED, *[a for s in sets for a in ("--set", s)])
    assert rc == 0, err
    line = one_line(err)
    assert line.startswith(f"rover-sim: warning: {TESTBED}: implausible: ") and word in line


def test_implausible_values_warn_in_sweep_and_wheel(capsys):
    rc, _, err = cli(capsys, "sweep", TESTBED, "--slips", "0.2", "--set", "sim.gravity=200",
                     "--set", "testbed.max_time=0.3", "--set", "testbed.min_time=0.2")
    assert rc == 0
    warn = [ln for ln in err.splitlines() if "implausible" in ln]
    assert len(warn) == 1 and "sim.gravity = 200" in warn[0]
    rc, _, err = cli(capsys, "wheel", "--soil", "dry_sand", "--radius", "125", "--width", "0.1",
                     "--load", "10", "--slip", "0.1", "--gravity", "100")
    assert rc == 0
    line = one_line(err)
    assert "implausible" in line and "--gravity = 100" in line and "radius 125" in line


def test_plausible_scenarios_do_not_warn(capsys):
    for scn in sorted((ROOT / "scenarios").glob("*.toml")):
        rc, _, err = cli(capsys, "check", scn)
        assert rc == 0 and err == "", (scn, err)


# ------------------------------------------------------------------------- the helper itself
def test_read_input_bounds_and_decodes(tmp_path, monkeypatch):
    f = tmp_path / "a.txt"
    f.write_bytes("héllo".encode())
    assert fileio.read_text(f, "x", 100) == "héllo"
    with pytest.raises(fileio.InputError, match="too large"):
        fileio.read_input(f, "x", 3)
    f.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(fileio.InputError, match=r"x: not UTF-8 text \(byte 0"):
        fileio.read_text(f, "x", 100)
    with pytest.raises(fileio.InputError, match="too large"):
        fileio.read_input("/proc/self/status", "x", 10)  # st_size 0, read bounded anyway
    monkeypatch.setenv(fileio.ENV_MAX, "123")
    assert fileio.max_bytes("trace") == 123


def test_atomic_write_removes_its_temp_on_any_exception(tmp_path):
    out = tmp_path / "t.bin"
    out.write_bytes(OLD)
    for exc in (KeyboardInterrupt, ValueError, OSError):
        def write(tmp, exc=exc):
            pathlib.Path(tmp).write_bytes(b"half")
            raise exc("stop")

        with pytest.raises((KeyboardInterrupt, ValueError, OSError)):
            fileio.atomic_write(out, write)
        assert out.read_bytes() == OLD and leftovers(tmp_path) == []
    fileio.atomic_write(out, lambda tmp: pathlib.Path(tmp).write_bytes(b"new"))
    assert out.read_bytes() == b"new" and leftovers(tmp_path) == []
    mode = out.stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask  # the usual mode, not mkstemp's 0600


# ------------------------------------------------- fit and wheel --conditions (issue 15's files)
DING = ROOT / "validation" / "data" / "ding2011_smooth.csv"


def test_fit_checks_its_outputs_before_fitting_and_keeps_old_files(tmp_path, capsys):
    old = tmp_path / "fitted.toml"
    old.write_text("keep me\n")
    (tmp_path / "plot.png").mkdir()          # --plot names a directory: refused before any work
    rc, out, err = cli(capsys, "fit", DING, "--soil", "dry_sand", "--fit", "k_phi,phi",
                       "-o", old, "--plot", tmp_path / "plot.png")
    assert rc == 2 and "--plot" in one_line(err) and out == ""
    assert old.read_text() == "keep me\n"
    assert not [p for p in tmp_path.iterdir() if fileio.TMP_MARK in p.name]


def test_conditions_file_that_is_not_a_regular_file(tmp_path, capsys):
    rc, _, err = cli(capsys, "wheel", "--soil", "dry_sand", "--conditions", tmp_path)
    assert rc == 2 and "is a directory" in one_line(err)
    rc, _, err = cli(capsys, "fit", "/dev/zero", "--soil", "dry_sand", "--fit", "k_phi",
                     "-o", tmp_path / "f.toml")
    assert rc == 2 and "character device" in one_line(err)
    assert list(tmp_path.iterdir()) == []
