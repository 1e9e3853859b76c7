"""Fuzz the command line (issue 17): random scenario values and types, random bytes as input files.

Every outcome must be exit 0 with a finite trace (``read_trace`` checks it) or exit 2 with one
line on stderr (warning lines aside), never a traceback, an internal error (exit 1), a hang or
unbounded memory.  Calls are in process (``rover_sim.cli.main``), short, and derandomized (the
suite's hypothesis profile, tests/conftest.py); a SIGALRM turns a hang into a failure, and a step
budget stops a valid but long run (a mutated ``sim.duration``) as a success.  The ``slow``
variants draw more examples.
"""
from __future__ import annotations

import collections
import json
import os
import pathlib
import resource
import signal
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rover_sim.cli import main
from rover_sim.trace import read_trace

ROOT = pathlib.Path(__file__).resolve().parent.parent
FLAT = ROOT / "scenarios" / "rocker_bogie_flat_sand.toml"
TESTBED = ROOT / "scenarios" / "single_wheel_slip_sweep.toml"
URDF_DIR = ROOT / "models" / "urdf"

TOL = {
    "max_steps": 400,          # steps one fuzzed run may take (a longer valid run stops there)
    "example_timeout_s": 120,  # one call longer than this is a hang
    "rss_growth_MiB": 1500,    # peak memory growth over a whole fuzz test
}
FAST = settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
SLOW = settings(max_examples=250, deadline=None, suppress_health_check=list(HealthCheck))


class _Hang(BaseException):
    """Raised by SIGALRM: not an Exception, so the CLI cannot swallow it."""


class _Budget(KeyboardInterrupt):
    """The step budget of a valid long run (the CLI reports it as an interrupt, exit 130)."""


@pytest.fixture
def guarded(monkeypatch):
    """main() with a step budget, a hang alarm and a memory watch; returns call(argv)."""
    from rover_sim import simulator

    real, steps = simulator.Simulator.advance, {"n": 0}

    def advance(self, *a, **k):
        steps["n"] += 1
        if steps["n"] > TOL["max_steps"]:
            raise _Budget()
        return real(self, *a, **k)

    monkeypatch.setattr(simulator.Simulator, "advance", advance)

    def on_alarm(signum, frame):
        raise _Hang()

    old = signal.signal(signal.SIGALRM, on_alarm)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

    def call(argv, capsys):
        steps["n"] = 0
        signal.alarm(TOL["example_timeout_s"])
        try:
            rc = main([str(a) for a in argv])
        finally:
            signal.alarm(0)
        out, err = capsys.readouterr()
        return rc, out, err, steps["n"] > TOL["max_steps"]

    yield call
    signal.signal(signal.SIGALRM, old)
    growth = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024  # kB -> MiB
    assert growth < TOL["rss_growth_MiB"], f"peak memory grew by {growth:.0f} MiB"


OUTCOMES: collections.Counter = collections.Counter()  # exit codes seen, per test (non-vacuous)


def check_outcome(rc: int, err: str, budget: bool, trace: pathlib.Path | None = None) -> None:
    """The contract: 0 with a finite trace, 2 with one line; 130 only for the step budget."""
    OUTCOMES[rc] += 1
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("rover-sim: warning: ")]
    if rc == 0:
        if trace is not None:
            read_trace(trace)  # dtypes, shapes, finite values, increasing time
        return
    if rc == 130:
        assert budget, err
        return
    assert rc == 2, f"exit {rc}: {err}"
    assert len(lines) == 1 and lines[0].startswith("rover-sim: "), err


# ------------------------------------------------------------ scenario values and types
def _leaves(d, prefix=""):
    for k, v in d.items():
        path = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            yield from _leaves(v, path)
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for i, item in enumerate(v):
                yield from _leaves(item, f"{path}[{i}]")
        else:
            yield path


KEYS = sorted(set(_leaves(tomllib.loads(FLAT.read_text()))) | {
    "record.every", "record.max_bytes", "record.terrain_spacing", "model.wheel_radius",
    "model.wheel_width", "model.floating", "model.wheels", "initial.sink", "initial.speed",
    "initial.joints", "terrain.kind", "terrain.file", "terrain.rms", "soil.file", "soil.n",
    "soil.k_phi", "soil.K", "contact.params.damping_ratio", "commands[0].limit",
    "commands[0].joints", "commands[0].times", "commands[0].values", "testbed.slip",
    "sim.v_max", "sim.baumgarte", "unknown_table.key", "sim.unknown",
    # whole tables replaced by a value of another type
    "sim", "model", "terrain", "soil", "contact", "contact.params", "initial", "initial.joints",
    "commands", "commands[0]", "record", "name"})

TOML_SPECIAL = ["nan", "-nan", "inf", "-inf", "0", "-0.0", "-1", "1e308", "5e-324", "[]", "{}",
                '""', "1979-05-27", "07:32:00", "[[1]]", "[1, 'a']", "{ a = 1 }", "x", "true",
                '"/dev/zero"', f'"{URDF_DIR / "four_wheel.urdf"}"', f'"{FLAT}"', '"heightmap"',
                '"rough"', '"slope"', '"wheels"', '"steering"', '["nope"]', "1e5", "0.9", "125"]


def _toml_float(x: float) -> str:
    return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(x), repr(x))


VALUES = st.one_of(
    st.sampled_from(TOML_SPECIAL),
    st.floats(allow_nan=True, allow_infinity=True).map(_toml_float),
    st.integers(-10**20, 10**20).map(str),
    st.text(max_size=12).map(json.dumps),
    st.lists(st.floats(-1e3, 1e3), max_size=4).map(lambda xs: "[" + ", ".join(map(repr, xs)) + "]"),
)
MUTATIONS = st.lists(st.tuples(st.sampled_from(KEYS), VALUES), min_size=1, max_size=3)


def _scenario_case(mutations, tmp_path, guarded, capsys):
    out = tmp_path / "t.npz"
    if out.exists():
        out.unlink()
    argv = ["run", FLAT, "--set", "sim.duration=0.02", "-o", out]
    for k, v in mutations:
        argv += ["--set", f"{k}={v}"]
    rc, _, err, budget = guarded(argv, capsys)
    check_outcome(rc, err, budget, out if rc == 0 else None)
    if rc != 0:
        assert not out.exists()


def _scenario_fuzz(profile, tmp_path_factory, guarded, capsys):
    OUTCOMES.clear()

    @profile
    @given(MUTATIONS)
    @example([("commands[0].limit", "nan")])
    @example([("sim.duration", "1e5"), ("record.dt", "0.001")])
    @example([("model.wheel_radius", "0.0")])
    @example([("sim.gravity", "1000")])
    @example([("terrain.kind", '"heightmap"')])
    @example([("soil.file", '"/dev/zero"')])
    @example([("sim.duration", "1e5")])
    @example([("sim.dt", "5e-324")])
    @example([("testbed.max_time", "1e308")])
    def case(mutations):
        _scenario_case(mutations, tmp_path_factory.mktemp("scn"), guarded, capsys)

    case()
    assert OUTCOMES[0] and OUTCOMES[2], OUTCOMES  # both outcomes drawn: the fuzz reaches runs


def test_mutated_main_scenario(tmp_path_factory, guarded, capsys):
    _scenario_fuzz(FAST, tmp_path_factory, guarded, capsys)


@pytest.mark.slow
def test_mutated_main_scenario_long(tmp_path_factory, guarded, capsys):
    _scenario_fuzz(SLOW, tmp_path_factory, guarded, capsys)


TESTBED_KEYS = sorted(set(_leaves(tomllib.loads(TESTBED.read_text()))) | {
    "testbed", "testbed.carriage_joint", "testbed.wheel_joint", "testbed.vertical_joint",
    "model.wheel_radius", "contact.law", "contact.params.damping_ratio"})
SWEEP_MUTATIONS = st.lists(st.tuples(st.sampled_from(TESTBED_KEYS), VALUES), min_size=1, max_size=3)
SLIPS = st.one_of(st.sampled_from(["0.2", "0,0.5", "-1,1", "-0.3"]),
                  st.sampled_from(["nan", "2", "", "0.1,x", "inf", ","]))


def _sweep_fuzz(profile, tmp_path_factory, guarded, capsys):
    OUTCOMES.clear()

    @profile
    @given(SWEEP_MUTATIONS, SLIPS)
    @example([("testbed.tol", "0.01")], "0.2")
    @example([("testbed.window", "1e300")], "0.2")
    @example([("testbed.wheel_joint", '"carriage_joint"')], "0.2")
    def case(mutations, slips):
        out = tmp_path_factory.mktemp("sweep") / "s.csv"
        argv = ["sweep", TESTBED, "--slips", slips, "--set", "testbed.max_time=0.15",
                "--set", "testbed.min_time=0.1", "--set", "testbed.window=0.05", "-o", out]
        for k, v in mutations:
            argv += ["--set", f"{k}={v}"]
        rc, _, err, budget = guarded(argv, capsys)
        check_outcome(rc, err, budget)
        assert out.exists() == (rc == 0)

    case()
    assert OUTCOMES[0] and OUTCOMES[2], OUTCOMES


def test_mutated_testbed_sweep(tmp_path_factory, guarded, capsys):
    _sweep_fuzz(FAST, tmp_path_factory, guarded, capsys)


@pytest.mark.slow
def test_mutated_testbed_sweep_long(tmp_path_factory, guarded, capsys):
    _sweep_fuzz(SLOW, tmp_path_factory, guarded, capsys)


# ---------------------------------------------------------------- random bytes as files
def _mutated(valid: bytes):
    """A valid file truncated, overwritten at a few places, or with bytes inserted."""
    n = len(valid)
    edits = st.lists(st.tuples(st.integers(0, max(n - 1, 0)), st.binary(min_size=1, max_size=8)),
                     max_size=6)
    return st.tuples(st.integers(0, n), edits, st.booleans()).map(
        lambda a: _apply(valid[:a[0]] if a[2] else valid, a[1]))


def _apply(data: bytes, edits) -> bytes:
    b = bytearray(data)
    for i, chunk in edits:
        i = min(i, len(b))
        b[i:i + len(chunk)] = chunk
    return bytes(b)


def _bytes_for(valid: bytes, prefix: bytes):
    return st.one_of(st.binary(max_size=4096), st.binary(max_size=512).map(lambda b: prefix + b),
                     _mutated(valid))


def _scenario_with(tmp: pathlib.Path, soil: str | None = None, heightmap: str | None = None) -> pathlib.Path:
    body = TESTBED.read_text().replace('"../models/urdf/', f'"{URDF_DIR}/')
    if soil:
        body = body.replace('preset = "azimi_2013"', f'file = "{soil}"')
    if heightmap:
        body = body.replace('kind = "flat"', f'kind = "heightmap"\nfile = "{heightmap}"\nspacing = 0.05')
    p = tmp / "scn.toml"
    p.write_text(body)
    return p


@pytest.fixture(scope="module")
def valid_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("valid")
    trace = d / "good.npz"
    assert main(["run", str(TESTBED), "--set", "sim.duration=0.05", "-o", str(trace)]) == 0
    from contact_laws.soil import PRESETS, soil_to_toml

    import matplotlib.image as mpimg

    hm, png = d / "h.npy", d / "h.png"
    np.save(hm, np.zeros((16, 16)))
    mpimg.imsave(png, np.linspace(0, 1, 256).reshape(16, 16), cmap="gray")
    return {"urdf": (URDF_DIR / "single_wheel_testbed.urdf").read_bytes(),
            "soil": soil_to_toml(PRESETS["azimi_2013"]).encode(),
            "npy": hm.read_bytes(), "png": png.read_bytes(), "trace": trace.read_bytes(),
            "trace_path": trace}


def _file_case(kind: str, data: bytes, tmp: pathlib.Path, valid_files, guarded, capsys):
    name = {"urdf": "r.urdf", "soil": "soil.toml", "npy": "h.npy", "png": "h.png",
            "trace": "t.npz"}[kind]
    f = tmp / name
    f.write_bytes(data)
    out = tmp / "out.npz"
    if kind == "urdf":
        argvs = [["run", TESTBED, "--set", "sim.duration=0.01", "--set", f'model.urdf="{f}"',
                  "-o", out]]
    elif kind == "soil":
        argvs = [["run", _scenario_with(tmp, soil=str(f)), "--set", "sim.duration=0.01", "-o", out]]
    elif kind in ("npy", "png"):
        argvs = [["run", _scenario_with(tmp, heightmap=str(f)), "--set", "sim.duration=0.01",
                  "-o", out]]
    else:
        out = tmp / "out.png"
        argvs = [["plot", f, "-o", out], ["compare", f, valid_files["trace_path"]]]
    for argv in argvs:
        if out.exists():
            out.unlink()
        rc, _, err, budget = guarded(argv, capsys)
        if argv[0] == "compare" and rc == 1:  # "differences": only for a trace that still reads
            read_trace(f)
            continue
        check_outcome(rc, err, budget, out if (rc == 0 and argv[0] == "run") else None)
        if rc != 0:
            assert not out.exists()


KINDS = {"urdf": b"<?xml version='1.0'?><robot name='r'>", "soil": b"n = 1.0\nk_c = ",
         "npy": b"\x93NUMPY\x01\x00", "png": b"\x89PNG\r\n\x1a\n", "trace": b"PK\x03\x04"}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_random_bytes_as_input_files(kind, valid_files, tmp_path_factory, guarded, capsys):
    valid = valid_files[kind]

    OUTCOMES.clear()

    @FAST
    @given(_bytes_for(valid, KINDS[kind]))
    @example(valid)
    def case(data):
        _file_case(kind, data, tmp_path_factory.mktemp(kind), valid_files, guarded, capsys)

    case()
    assert OUTCOMES[2], OUTCOMES
    print(kind, dict(OUTCOMES))


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_random_bytes_as_input_files_long(kind, valid_files, tmp_path_factory, guarded, capsys):
    valid = valid_files[kind]

    @SLOW
    @given(_bytes_for(valid, KINDS[kind]))
    @example(valid)
    def case(data):
        _file_case(kind, data, tmp_path_factory.mktemp(kind), valid_files, guarded, capsys)

    case()
