"""The command line (DESIGN §6): every scenario under every law, sweeps, bad input, determinism.

Most tests call ``rover_sim.cli.main(argv)`` in process (fast); a few go through a subprocess
(``python -m rover_sim`` and the ``rover-sim`` console script) to test exit codes, the real
Ctrl-C path and that no traceback reaches the user.
"""
from __future__ import annotations

import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from contact_laws import available_laws
from rover_sim.fileio import TMP_MARK
from rover_sim.cli import main
from tests.cli_helpers import run_cli, subprocess_env as _env
from rover_sim.testbed import read_csv
from rover_sim.trace import read_trace

ROOT = pathlib.Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
TESTBED = ROOT / "scenarios" / "single_wheel_slip_sweep.toml"
FLAT = ROOT / "scenarios" / "rocker_bogie_flat_sand.toml"
LAWS = [name for name in available_laws() if name != "null"]  # 'null' is free flight, no contact
SHORT = ("--set", "sim.duration=0.1")




def _leftovers(d: pathlib.Path) -> list[str]:
    """Files other than the inputs we put there (temporary files included)."""
    return sorted(p.name for p in d.iterdir() if p.suffix in (".npz", ".csv", ".png", ".html")
                  or TMP_MARK in p.name)


# --------------------------------------------------------------------- every scenario, every law
@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda p: p.stem)
def test_every_scenario_runs_with_every_law(scenario, law, tmp_path, capsys):
    out = tmp_path / "trace.npz"
    extra = []
    if "[testbed]" in scenario.read_text() and law == "ideal_rolling":
        # no-slip contact contradicts a prescribed slip; the rig at zero slip is consistent
        extra = ["--set", "testbed.slip=0.0"]
    rc, stdout, err = run_cli(capsys, "run", scenario, "--law", law, *SHORT, *extra, "-o", out)
    assert rc == 0, err
    assert err == ""  # no progress bar when stderr is not a terminal
    tr = read_trace(out)  # the schema check
    meta = tr["meta"]
    assert meta["law"] == law
    assert meta["scenario"]["name"] == scenario.stem
    assert len(tr["time"]) >= 2 and tr["time"][-1] == pytest.approx(0.1, abs=0.011)
    assert tr["terrain_z"].shape == (len(tr["terrain_x"]), len(tr["terrain_y"]))
    assert "distance" in stdout and "max sinkage" in stdout


class _StubSim:
    """What warm_up calls: a first step that takes ``seconds``."""

    def __init__(self, seconds):
        self.seconds = seconds

    def create_data(self):
        return None

    def step(self, *args):
        time.sleep(self.seconds)


def test_a_long_first_step_is_announced_while_it_runs_and_a_short_one_is_not(capsys):
    """The warm-up tells the user before a long compile, not after it; ``rover-sim run`` passes the
    note on a terminal only (stderr stays empty for scripts, as the tests above check)."""
    from rover_sim.cli import _compiling_note
    from rover_sim.run import warm_up

    calls = []
    t = warm_up(_StubSim(0.5), None, None, lambda: calls.append(time.perf_counter()), after=0.05)
    assert len(calls) == 1 and t >= 0.5
    calls.clear()
    warm_up(_StubSim(0.0), None, None, lambda: calls.append(1), after=0.3)
    time.sleep(0.4)                                  # the cancelled timer never fires
    assert calls == []
    _compiling_note()
    err = capsys.readouterr().err
    assert err.startswith("rover-sim: compiling the Numba kernels") and err.count("\n") == 1


def test_scenarios_exist():
    names = {p.stem for p in SCENARIOS}
    assert {"single_wheel_slip_sweep", "rocker_bogie_flat_sand", "rocker_bogie_slope_20deg",
            "rocker_bogie_rough_terrain", "rocker_bogie_step_obstacle", "four_wheel_skid_turn",
            "lunar_rover_regolith"} <= names


def test_testbed_ideal_rolling_with_slip_is_refused(tmp_path, capsys):
    """Contradictory constraints blow the multipliers up: a clear error, no trace."""
    out = tmp_path / "t.npz"
    rc, _, err = run_cli(capsys, "run", TESTBED, "--law", "ideal_rolling", *SHORT, "-o", out)
    assert rc == 2
    assert "contradict" in err and "step" in err and str(TESTBED) in err
    assert not out.exists()


# ------------------------------------------------------------------------------------- run
def test_run_summary_and_meta(tmp_path, capsys):
    out = tmp_path / "flat.npz"
    rc, stdout, err = run_cli(capsys, "run", FLAT, "--set", "sim.duration=0.3", "-o", out)
    assert rc == 0, err
    for word in ("distance", "mean slip", "max sinkage", "energy used", "wall time",
                 "real-time factor", "left_front_wheel", "right_rear_wheel"):
        assert word in stdout
    # the rover (a line per wheel and per joint, 15 here) and the summary: two screens at most
    assert len(stdout.splitlines()) < 40
    tr = read_trace(out)
    meta = tr["meta"]
    assert meta["versions"]["numpy"] == np.__version__
    assert {"rover_sim", "pinocchio"} <= set(meta["versions"])
    assert meta["law_params"]["damping_ratio"] == 1.0
    assert os.path.isabs(meta["urdf"]) and meta["urdf"].endswith("rocker_bogie.urdf")
    assert meta["floating"] is True
    assert meta["wheel_radius"] == [0.125] * 6
    assert any(r.startswith("mimic:") for r in meta["row_names"])
    assert meta["soil"]["name"] == "mars_regolith"
    assert meta["scenario"]["sim"]["duration"] == 0.3  # the override is what is recorded
    assert list(tr["wheel_names"]) == meta["wheel_names"]


def test_same_run_twice_is_bit_identical(tmp_path, capsys):
    paths = [tmp_path / "a.npz", tmp_path / "b.npz"]
    for p in paths:
        assert run_cli(capsys, "run", FLAT, "--set", "sim.duration=0.2", "-o", p)[0] == 0
    with np.load(paths[0]) as a, np.load(paths[1]) as b:
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
            assert np.array_equal(a[k], b[k]), k  # bit for bit (no tolerance)


def test_trace_default_name_and_no_trace(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run_cli(capsys, "run", TESTBED, "--set", "sim.duration=0.05")[0] == 0
    assert (tmp_path / "single_wheel_slip_sweep.npz").is_file()
    rc, out, _ = run_cli(capsys, "run", TESTBED, "--set", "sim.duration=0.05", "--no-trace",
                         "--set", "name=other")
    assert rc == 0 and "drawbar pull" in out
    assert not (tmp_path / "other.npz").exists()


# ------------------------------------------------------------------------- sweep and wheel
SWEEP_SLIPS = "0.1,0.2,0.3,0.45"


def test_sweep_rises_with_slip_and_agrees_with_wheel(tmp_path, capsys):
    csv_path, png = tmp_path / "sweep.csv", tmp_path / "sweep.png"
    rc, _, err = run_cli(capsys, "sweep", TESTBED, "--slips", SWEEP_SLIPS, "--jobs", "2",
                         "-o", csv_path, "--plot", png)
    assert rc == 0, err
    sw = read_csv(csv_path.read_text())
    head = csv_path.read_text().splitlines()[0].split(",")
    assert head[:5] == ["slip", "sinkage_m", "drawbar_pull_N", "torque_Nm", "normal_load_N"]
    assert np.all(sw["steady"] == 1)
    assert np.all(sw["time_s"] < 15.0)  # detected, not the time limit
    assert np.all(np.diff(sw["drawbar_pull_N"]) > 0)
    assert np.all(np.diff(sw["sinkage_m"]) > 0)
    assert np.all(np.diff(sw["torque_Nm"]) > 0)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the same wheel and soil through `wheel` (Bekker's steady-state solver)
    rc, out, err = run_cli(capsys, "wheel", "--law", "bekker", "--soil", "azimi_2013",
                           "--radius", "0.15", "--width", "0.1", "--load", "164.808",
                           "--slip", SWEEP_SLIPS)
    assert rc == 0, err
    wh = read_csv(out)
    assert out.splitlines()[0].split(",")[:5] == head[:5]
    np.testing.assert_allclose(wh["slip"], sw["slip"])
    W = 164.808
    for col in ("sinkage_m", "drawbar_pull_N", "torque_Nm", "normal_load_N"):
        # 2 %; drawbar pull crosses zero near s = 0.15, so there it is compared to 2 % of 5 % of
        # the load (0.1 % of W)
        scale = np.maximum(np.abs(wh[col]), 0.05 * W if col == "drawbar_pull_N" else 0.0)
        assert np.all(np.abs(sw[col] - wh[col]) <= 0.02 * scale), (col, sw[col], wh[col])


def test_sweep_serial_equals_parallel(capsys):
    rc1, out1, _ = run_cli(capsys, "sweep", TESTBED, "--slips", "0.2", "--set", "testbed.min_time=0.5")
    rc2, out2, _ = run_cli(capsys, "sweep", TESTBED, "--slips", "0.2,0.2", "--jobs", "2",
                           "--set", "testbed.min_time=0.5")
    assert rc1 == rc2 == 0
    line = out1.splitlines()[1]
    assert out2.splitlines()[1:] == [line, line]  # processes give the same numbers, in order


def test_sweep_warns_when_not_steady(capsys):
    rc, out, err = run_cli(capsys, "sweep", TESTBED, "--slips", "0.3",
                           "--set", "testbed.max_time=0.3", "--set", "testbed.min_time=0.1")
    assert rc == 0
    assert "steady state not reached" in err
    assert read_csv(out)["steady"][0] == 0


def test_wheel_dynamic_test_bed_for_a_law_without_solver(capsys):
    """Coulomb has no steady-state solver: the test bed runs; a sliding wheel gives μW."""
    W, r = 200.0, 0.15
    rc, out, err = run_cli(capsys, "wheel", "--law", "coulomb", "--soil", "dry_sand", "--radius", r,
                           "--width", "0.1", "--load", W, "--slip", "0.2,0.5")
    assert rc == 0, err
    t = read_csv(out)
    assert np.all(t["steady"] == 1)
    np.testing.assert_allclose(t["normal_load_N"], W, rtol=1e-3)
    np.testing.assert_allclose(t["drawbar_pull_N"], 0.6 * W, rtol=1e-3)  # μ = 0.6, sliding
    np.testing.assert_allclose(t["torque_Nm"], 0.6 * W * r, rtol=2e-3)
    np.testing.assert_allclose(t["sinkage_m"], W / 1e5, rtol=1e-2)      # k_n = 1e5 N/m


def test_wheel_law_parameter(capsys):
    rc, out, err = run_cli(capsys, "wheel", "--law", "coulomb", "--param", "mu=0.3", "--soil",
                           "dry_sand", "--radius", "0.15", "--width", "0.1", "--load", "100",
                           "--slip", "0.5")
    assert rc == 0, err
    assert read_csv(out)["drawbar_pull_N"][0] == pytest.approx(30.0, rel=1e-3)


# ----------------------------------------------------------------------------- bad input
def _write(d: pathlib.Path, name: str, text: str) -> pathlib.Path:
    p = d / name
    p.write_text(text)
    return p


def _scenario_text(**replace) -> str:
    """The test-bed scenario with absolute paths and some lines replaced."""
    text = TESTBED.read_text().replace('"../models/', f'"{ROOT}/models/')
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


NO_WHEEL_URDF = """<?xml version="1.0"?>
<robot name="brick">
  <link name="body">
    <inertial><mass value="2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <collision><geometry><box size="0.4 0.3 0.2"/></geometry></collision>
  </link>
  <link name="arm">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="arm_joint" type="revolute">
    <parent link="body"/><child link="arm"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
</robot>
"""


def _case_missing(d):
    return d / "nope.toml", "file", ()


def _case_invalid_toml(d):
    return _write(d, "bad.toml", "name = 'x'\n[sim\ndt = 0.001\n"), "toml", ()


def _case_unknown_key(d):
    return _write(d, "s.toml", _scenario_text(**{"dt = 0.001": "dt = 0.001\ntimestep = 0.002"})), \
        "sim.timestep", ()


def _case_wrong_type(d):
    return _write(d, "s.toml", _scenario_text(**{"duration = 4.0": 'duration = "long"'})), \
        "sim.duration", ()


def _case_unknown_law(d):
    return _write(d, "s.toml", _scenario_text(**{'law = "bekker"': 'law = "magic"'})), \
        "contact.law", ()


def _case_unknown_law_option(d):
    return TESTBED, "contact.law", ("--law", "magic")


def _case_unknown_soil(d):
    return _write(d, "s.toml", _scenario_text(**{'preset = "azimi_2013"': 'preset = "moon_cheese"'})), \
        "soil.preset", ()


def _case_bad_soil_value(d):
    return _write(d, "s.toml", _scenario_text(**{'preset = "azimi_2013"': 'preset = "azimi_2013"\nk_phi = -5'})), \
        "soil.k_phi", ()


def _case_negative_dt(d):
    return _write(d, "s.toml", _scenario_text(**{"dt = 0.001": "dt = -0.001"})), "sim.dt", ()


def _case_negative_dt_set(d):
    return TESTBED, "sim.dt", ("--set", "sim.dt=-1e-3")


def _case_slip_out_of_range(d):
    return _write(d, "s.toml", _scenario_text(**{"slip = 0.2 ": "slip = 1.5 "})), "testbed.slip", ()


def _case_law_param_out_of_range(d):
    return TESTBED, "contact.params.damping_ratio", ("--set", "contact.params.damping_ratio=-1")


def _case_urdf_without_wheels(d):
    _write(d, "brick.urdf", NO_WHEEL_URDF)
    text = _scenario_text(**{f'"{ROOT}/models/urdf/single_wheel_testbed.urdf"': '"brick.urdf"'})
    return _write(d, "s.toml", text), "model.wheels", ()


def _case_heightmap_nan(d):
    Z = np.zeros((8, 8))
    Z[3, 4] = np.nan
    np.save(d / "holes.npy", Z)
    text = _scenario_text(**{'kind = "flat"': 'kind = "heightmap"\nfile = "holes.npy"\nspacing = 0.1'})
    return _write(d, "s.toml", text), "terrain.file", ()


BAD = {name[len("_case_"):]: fn for name, fn in sorted(globals().items()) if name.startswith("_case_")}


@pytest.mark.parametrize("case", sorted(BAD))
@pytest.mark.parametrize("command", ["run", "check"])
def test_bad_input_exits_2_with_one_line(case, command, tmp_path, capsys):
    src = tmp_path / "in"
    src.mkdir()
    path, field, extra = BAD[case](src)
    out = tmp_path / "out"
    out.mkdir()
    argv = [command, path, *extra] + (["-o", out / "t.npz"] if command == "run" else [])
    rc, stdout, err = run_cli(capsys, *argv)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"rover-sim: {path}: "), lines[0]
    assert f": {field}" in lines[0], lines[0]
    assert "Traceback" not in err
    assert _leftovers(out) == [] and _leftovers(src) == []


def test_bad_slip_on_the_command_line(tmp_path, capsys):
    rc, _, err = run_cli(capsys, "sweep", TESTBED, "--slips", "0.1,1.5", "-o", tmp_path / "s.csv")
    assert rc == 2 and "--slips" in err and "1.5" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "s.csv").exists()
    rc, _, err = run_cli(capsys, "wheel", "--soil", "dry_sand", "--radius", "0.1", "--width", "0.1",
                         "--load", "10", "--slip", "-2")
    assert rc == 2 and "--slip" in err


def test_wheel_bad_soil_and_law(capsys):
    base = ["wheel", "--radius", "0.1", "--width", "0.1", "--load", "10", "--slip", "0.1"]
    rc, _, err = run_cli(capsys, *base, "--soil", "moon_cheese")
    assert rc == 2 and "--soil" in err and "dry_sand" in err  # lists the presets
    rc, _, err = run_cli(capsys, *base, "--soil", "dry_sand", "--law", "magic")
    assert rc == 2 and "--law" in err and "bekker" in err


def test_sweep_needs_a_testbed(capsys):
    rc, _, err = run_cli(capsys, "sweep", FLAT, "--slips", "0.1")
    assert rc == 2 and f"{FLAT}: testbed" in err


def test_divergence_names_step_and_time(tmp_path, capsys):
    out = tmp_path / "d.npz"
    rc, _, err = run_cli(capsys, "run", FLAT, "--set", "sim.dt=0.2", "--set", "sim.duration=2",
                         "-o", out)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1
    assert f"{FLAT}: sim: simulation diverged at step" in err and "(t = " in err
    assert not out.exists() and _leftovers(tmp_path) == []


def test_interrupt_leaves_no_file(tmp_path, capsys, monkeypatch):
    from rover_sim import simulator

    real = simulator.Simulator.advance
    calls = {"n": 0}

    def advance(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 50:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(simulator.Simulator, "advance", advance)
    out = tmp_path / "t.npz"
    rc, _, err = run_cli(capsys, "run", FLAT, "-o", out)
    assert rc == 130 and "interrupted" in err
    assert _leftovers(tmp_path) == []


# ------------------------------------------------------------------------- other commands
def test_plot(tmp_path, capsys):
    tr, png = tmp_path / "t.npz", tmp_path / "t.png"
    assert run_cli(capsys, "run", "--law", "visco_elastic", FLAT, *SHORT, "-o", tr)[0] == 0
    rc, _, err = run_cli(capsys, "plot", tr, "-o", png)
    assert rc == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_plot_and_play_bad_trace(tmp_path, capsys):
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    for argv in (["plot", tmp_path / "none.npz", "-o", tmp_path / "x.png"],
                 ["plot", tmp_path / "junk.npz", "-o", tmp_path / "x.png"],
                 ["play", tmp_path / "junk.npz", "--html", tmp_path / "x.html"]):
        rc, _, err = run_cli(capsys, *argv)
        assert rc == 2 and len(err.strip().splitlines()) == 1 and "rover-sim: " in err
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "x.html").exists()


def test_check_prints_a_summary(capsys):
    rc, out, err = run_cli(capsys, "check", ROOT / "scenarios" / "four_wheel_skid_turn.toml")
    assert rc == 0, err
    assert "ok" in out.splitlines()[0]
    assert "front_left_wheel" in out and "speed" in out and "sandy_loam" in out


def test_laws_soils_schema(capsys):
    rc, out, _ = run_cli(capsys, "laws")
    assert rc == 0
    for name in LAWS:
        assert name in out
    assert "k_n" in out and "N/m" in out and "damping_ratio" in out
    rc, out, _ = run_cli(capsys, "soils")
    assert rc == 0 and "dry_sand" in out and "lunar_nominal" in out and "N/m^(n+1)" in out
    assert "source:" in out and "Wong" in out
    rc, out, _ = run_cli(capsys, "soils", "--toml", "dry_sand")
    assert rc == 0 and "k_phi = " in out
    rc, out, _ = run_cli(capsys, "schema")
    assert rc == 0 and "[testbed]" in out and "load_N" in out and "[record]" in out


@pytest.mark.parametrize("command", ["run", "sweep", "wheel", "plot", "play", "check", "laws",
                                     "soils", "schema"])
def test_help_everywhere(command, capsys):
    rc, out, _ = run_cli(capsys, command, "--help")
    assert rc == 0 and "usage: rover-sim" in out


def test_version(capsys):
    rc, out, _ = run_cli(capsys, "--version")
    assert rc == 0 and out.startswith("rover-sim 0.1.0")


# ---------------------------------------------------------------------------- subprocesses
def test_python_m_rover_sim_run(tmp_path):
    out = tmp_path / "t.npz"
    p = subprocess.run([sys.executable, "-m", "rover_sim", "run", str(TESTBED), "--set",
                        "sim.duration=0.05", "-o", str(out)], capture_output=True, text=True,
                       env=_env(), cwd=tmp_path, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "drawbar pull" in p.stdout and p.stderr == ""
    read_trace(out)


def test_console_script_bad_input(tmp_path):
    exe = shutil.which("rover-sim", path=os.path.dirname(sys.executable) + os.pathsep
                       + os.environ.get("PATH", ""))
    cmd = [exe] if exe else [sys.executable, "-m", "rover_sim"]
    p = subprocess.run(cmd + ["run", str(tmp_path / "missing.toml")], capture_output=True,
                       text=True, env=_env(), timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip() == f"rover-sim: {tmp_path / 'missing.toml'}: file: not found"
    p = subprocess.run(cmd + ["--version"], capture_output=True, text=True, env=_env(), timeout=120)
    assert p.returncode == 0 and p.stdout.startswith("rover-sim ")


@pytest.mark.parametrize("argv", [
    ["run", str(FLAT), "--set", "sim.duration=100", "-o"],
    ["sweep", str(TESTBED), "--jobs", "3", "--set", "testbed.max_time=100",
     "--set", "testbed.min_time=90", "-o"],  # not steady before 90 s: busy when Ctrl-C comes
], ids=["run", "sweep-jobs"])
def test_ctrl_c_in_a_real_process(argv, tmp_path):
    out = tmp_path / ("t.npz" if argv[0] == "run" else "t.csv")
    p = subprocess.Popen([sys.executable, "-m", "rover_sim", *argv, str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    time.sleep(5.0)  # imports, model build, and some steps
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert err.strip() == "rover-sim: interrupted"
    assert _leftovers(tmp_path) == []


def test_meta_is_plain_json(tmp_path, capsys):
    out = tmp_path / "t.npz"
    assert run_cli(capsys, "run", TESTBED, "--set", "sim.duration=0.05", "-o", out)[0] == 0
    with np.load(out) as z:
        meta = json.loads(str(z["meta"]))
    assert meta["testbed"]["load_N"] == pytest.approx(164.808)
    assert meta["scenario"]["testbed"]["slip"] == 0.2
