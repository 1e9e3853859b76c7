"""``rover-sim study`` (issue 19): grid, cases and Monte Carlo of scenario variations on Dask.

What it must show: a 2 × 3 grid gives the same table with ``--jobs 2`` and through a Dask
``LocalCluster`` started here (``--scheduler``); a failing variation is a row with its message;
an interrupted study, resumed, runs only the missing rows; Monte Carlo with a seed is
reproducible row for row and draws what NumPy's generator draws; bad study files exit 2 with one
line before any run.  The metrics are checked against what the single-wheel test bed prescribes
(carriage speed V and slip s are constraints: distance = V·T, slip = s) and against the trace.
"""
from __future__ import annotations

import csv
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.cli_helpers import ROOT, run_cli, subprocess_env

STUDIES = ROOT / "tests" / "studies"

TOL = {
    "distance_m": 1e-9,      # m: the carriage is a velocity constraint, V·T = 0.1 m/s × T
    "slip": 1e-3,            # the rig prescribes the slip; the regularised slip near s reads 1e-5 low
    "sample": 0.0,           # Monte Carlo samples: bit for bit NumPy's draws (repr round-trips)
    "climb_slip": 0.05,      # slope climb against the steady state at the mean wheel load (±20 % loads)
}
SKIP_COLUMNS = ("wall_s", "trace")  # the only columns that may differ between engines


def _read(path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _same_table(a, b) -> None:
    ra, rb = _read(a), _read(b)
    assert len(ra) == len(rb)
    assert list(ra[0]) == list(rb[0])
    for x, y in zip(ra, rb):
        for k in x:
            if k not in SKIP_COLUMNS:
                assert x[k] == y[k], (k, x[k], y[k])


@pytest.fixture(scope="module")
def dask_cluster():
    import logging

    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=":0", silence_logs=logging.ERROR)
    yield cluster
    cluster.close()


def test_grid_same_table_on_jobs_and_dask_cluster(tmp_path, capsys, dask_cluster):
    a, b = tmp_path / "jobs2.csv", tmp_path / "dask.csv"
    rc, out, err = run_cli(capsys, "study", STUDIES / "grid_2x3.toml", "-o", a, "--jobs", "2")
    assert rc == 0, err
    assert "6 run now" in out and "ok 6" in out
    rc, out, err = run_cli(capsys, "study", STUDIES / "grid_2x3.toml", "-o", b,
                           "--scheduler", dask_cluster.scheduler_address)
    assert rc == 0, err
    assert f"Dask scheduler {dask_cluster.scheduler_address}" in out
    _same_table(a, b)
    rows = _read(a)
    from rover_sim.study import load_study, metric_columns
    st = load_study(STUDIES / "grid_2x3.toml")
    cols = list(rows[0])
    assert cols[cols.index("success") + 1:cols.index("message")] == metric_columns(st.metrics, ["wheel"])
    # the last key varies fastest; the rig prescribes carriage speed and slip (scenario file)
    assert [(r["testbed.slip"], r["soil.preset"]) for r in rows] == [
        (s, p) for s in ("0.1", "0.3") for p in ("azimi_2013", "dry_sand", "mars_regolith")]
    for r in rows:
        assert r["status"] == "ok" and r["success"] == "1"
        assert abs(float(r["distance_m"]) - 0.1 * 0.3) < TOL["distance_m"]
        assert abs(float(r["progress_m"]) - 0.1 * 0.3) < TOL["distance_m"]
        assert abs(float(r["mean_slip"]) - float(r["testbed.slip"])) < TOL["slip"]
        assert abs(float(r["final_slip"]) - float(r["testbed.slip"])) < TOL["slip"]
        assert float(r["final_sinkage_m:wheel"]) <= float(r["max_sinkage_m:wheel"])
        assert float(r["energy_J"]) > 0.0
    # softer soil sinks deeper: dry sand's k_phi is below mars_regolith's (same n)
    z = {(r["testbed.slip"], r["soil.preset"]): float(r["max_sinkage_m"]) for r in rows}
    assert z[("0.1", "dry_sand")] > z[("0.1", "mars_regolith")]
    if (tmp_path / "jobs2.parquet").exists():
        import pyarrow.parquet as pq

        t = pq.read_table(tmp_path / "jobs2.parquet")
        assert t.num_rows == 6 and t.column("case").to_pylist() == list(range(6))


_FORKSERVER_PROBE = """
import sys
from rover_sim import study as S
S.prestart(sys.argv[1])
client, cluster = S._client(2, None)
def probe():
    import os
    from rover_sim import step
    return os.getppid(), len(step.step_bekker_box.signatures)   # the test bed: no body points
print(*client.run(probe).values())
client.close(); cluster.close()
"""


@pytest.mark.skipif("forkserver" not in __import__("multiprocessing").get_all_start_methods(),
                    reason="the platform has no forkserver (workers are spawned)")
def test_local_workers_fork_from_a_warmed_server(tmp_path):
    """`--jobs` workers are forked from one server (the same parent, not this process) that has
    already loaded the base scenario's compiled step (bekker here): no run has happened yet, and
    each worker already holds the kernel's compiled signature."""
    r = subprocess.run([sys.executable, "-c", _FORKSERVER_PROBE, str(STUDIES / "grid_2x3.toml")],
                       capture_output=True, text=True, timeout=300, env=subprocess_env())
    assert r.returncode == 0, r.stderr
    (ppid_a, n_a), (ppid_b, n_b) = [tuple(int(x) for x in part.strip(" ()").split(","))
                                    for part in r.stdout.strip().split(") (")]
    assert ppid_a == ppid_b and n_a >= 1 and n_b >= 1, r.stdout


def _bekker_signatures():
    """Signatures of the fused step the studies' base scenario runs: the single-wheel test bed
    has no body-contact points, so the ``_box`` variant (checked in the test below)."""
    from rover_sim import step
    return len(step.step_bekker_box.signatures)


def test_the_study_base_scenario_runs_the_box_step():
    from rover_sim import step
    from rover_sim.scenario import build, load_scenario

    sim = build(load_scenario(ROOT / "scenarios" / "single_wheel_slip_sweep.toml", [])).sim
    assert sim.law.name == "bekker" and sim.extras.n_pts == 0
    assert step.FUSED[sim.kernel.evaluate][1] is step.step_bekker_box


def test_scheduler_workers_are_warmed_while_the_study_is_checked(dask_cluster):
    """`--scheduler`: before the runs, the cluster's workers are asked (in the background) to
    load the base scenario's compiled step; each holds it soon after, with no run submitted."""
    from distributed import Client

    from rover_sim.study import prewarm

    with Client(dask_cluster.scheduler_address) as c:
        c.restart()                       # fresh worker processes: nothing loaded yet
        assert set(c.run(_bekker_signatures).values()) == {0}
        prewarm(dask_cluster.scheduler_address, str(STUDIES / "grid_2x3.toml")).join()
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline:
            got = c.run(_bekker_signatures)
            if all(n >= 1 for n in got.values()):
                break
            time.sleep(0.25)
        assert all(n >= 1 for n in got.values()), got


def test_failing_variation_is_a_row_with_its_message(tmp_path, capsys):
    out_csv = tmp_path / "failing.csv"
    rc, out, err = run_cli(capsys, "study", STUDIES / "failing.toml", "-o", out_csv)
    assert rc == 0, err  # the study itself succeeded
    rows = _read(out_csv)
    assert [r["status"] for r in rows] == ["ok", "diverged", "failed"]
    assert "velocity reached" in rows[1]["message"] and "limit 0.001" in rows[1]["message"]
    assert rows[2]["message"] == ("user metric study_metrics.refuse_steep: ValueError: refusing "
                                  "slip 0.3 on purpose")
    # the user metric reads the trace: the carriage's x travel equals the integrated progress
    assert abs(float(rows[0]["carriage_x"]) - float(rows[0]["progress_m"])) < TOL["distance_m"]
    assert abs(float(rows[0]["carriage_x"]) - 0.1 * 0.2) < TOL["distance_m"]
    assert float(rows[0]["peak_sinkage_mm"]) > 0.0
    assert "diverged 1, failed 1" in out and "case    2 failed" in out
    rc, _, err = run_cli(capsys, "study", STUDIES / "failing.toml", "-o", out_csv, "--plot",
                         tmp_path / "f.png", "--plot-metric", "progress_m")
    assert rc == 0, err  # a heat map with empty (diverged) and "base" cells
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"


def test_resume_runs_only_the_missing_rows(tmp_path, capsys):
    out_csv = tmp_path / "grid.csv"
    rc, _, err = run_cli(capsys, "study", STUDIES / "grid_2x3.toml", "-o", out_csv)
    assert rc == 0, err
    full = _read(out_csv)
    keep = [full[i] for i in (0, 2, 3, 5)]  # rows 1 and 4 lost, as if interrupted
    with open(out_csv, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, list(full[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(keep)
    rc, out, err = run_cli(capsys, "study", STUDIES / "grid_2x3.toml", "-o", out_csv)
    assert rc == 0, err
    assert "2 run now" in out and "4 already in the table" in out
    again = _read(out_csv)
    _same_table(out_csv, out_csv)
    for i in (0, 2, 3, 5):  # untouched rows keep their own wall time: they were not rerun
        assert again[i] == full[i]
    for i in (1, 4):
        assert {k: v for k, v in again[i].items() if k != "wall_s"} == \
               {k: v for k, v in full[i].items() if k != "wall_s"}
    rc, out, _ = run_cli(capsys, "study", STUDIES / "grid_2x3.toml", "-o", out_csv)
    assert rc == 0 and "0 run now, 6 already" in out


@pytest.mark.slow
def test_interrupted_study_keeps_finished_rows(tmp_path):
    study = tmp_path / "slow.toml"
    study.write_text((STUDIES / "grid_2x3.toml").read_text()
                     .replace('"sim.duration=0.3"', '"sim.duration=3.0"')
                     .replace("../../scenarios", str(ROOT / "scenarios")))
    out_csv = tmp_path / "slow.csv"
    cmd = [sys.executable, "-m", "rover_sim", "study", str(study), "-o", str(out_csv)]
    p = subprocess.Popen(cmd, env=subprocess_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        if out_csv.exists() and len(_read(out_csv)) >= 1:
            break
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    rows = _read(out_csv)
    if p.returncode == 0:  # pragma: no cover - the machine ran all six before the signal
        pytest.skip("the study finished before it could be interrupted")
    assert p.returncode == 130, err
    assert err.strip().splitlines()[-1] == "rover-sim: interrupted"
    assert 1 <= len(rows) < 6 and all(r["status"] == "ok" for r in rows)
    done = {r["case"]: r for r in rows}
    p2 = subprocess.run(cmd, env=subprocess_env(), capture_output=True, text=True, timeout=300)
    assert p2.returncode == 0, p2.stderr
    assert f"{6 - len(rows)} run now" in p2.stdout and f"{len(rows)} already" in p2.stdout
    final = _read(out_csv)
    assert len(final) == 6
    for r in final:
        if r["case"] in done:
            assert r == done[r["case"]]


def test_monte_carlo_reproducible_and_numpy_draws(tmp_path, capsys):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    for out_csv in (a, b):
        rc, _, err = run_cli(capsys, "study", STUDIES / "monte_carlo.toml", "-o", out_csv)
        assert rc == 0, err
    _same_table(a, b)
    rows = _read(a)
    rng = np.random.default_rng(7)  # the file's seed, keys in the file's order
    k_phi = rng.lognormal(np.log(4.1e5), 0.3, 4)
    phi = rng.normal(30.0, 2.0, 4)
    slip = rng.uniform(0.1, 0.4, 4)
    for i, r in enumerate(rows):
        assert abs(float(r["soil.k_phi"]) - k_phi[i]) <= TOL["sample"]
        assert abs(float(r["soil.friction_angle_deg"]) - phi[i]) <= TOL["sample"]
        assert abs(float(r["testbed.slip"]) - slip[i]) <= TOL["sample"]
        assert abs(float(r["mean_slip"]) - slip[i]) < TOL["slip"]  # the sample reached the run
    # and another seed draws other samples
    other = tmp_path / "seed8.toml"
    other.write_text((STUDIES / "monte_carlo.toml").read_text().replace("seed = 7", "seed = 8")
                     .replace("../../scenarios", str(ROOT / "scenarios")))
    from rover_sim.study import load_study
    s8 = load_study(other)
    assert dict(s8.cases[0].values)["soil.k_phi"] != k_phi[0]


@pytest.mark.slow
def test_stuck_and_ok_on_slopes(tmp_path, capsys):
    """The rocker–bogie on dry sand under Mars gravity: on the flat it drives off; on 25° its
    wheels spin (slip → 1) and it slides back (the scenario file's drawbar-pull argument:
    climbing needs tan 25° ≈ 0.47 W per wheel, dry sand gives ≈ 0.04 W)."""
    study = tmp_path / "stuck.toml"
    study.write_text(f"""
[study]
name = "stuck"
scenario = "{ROOT / 'scenarios' / 'rocker_bogie_slope_20deg.toml'}"
set = ["sim.duration=3.0"]
metrics = ["progress", "final_slip", "time_to_goal"]
goal_distance = 0.05
stuck_speed = 0.01
[grid]
"terrain.angle_deg" = [0.0, 25.0]
""")
    rc, out, err = run_cli(capsys, "study", study, "-o", tmp_path / "s.csv", "--jobs", "2",
                           "--plot", tmp_path / "s.png")
    assert rc == 0, err
    flat, steep = _read(tmp_path / "s.csv")
    assert flat["status"] == "ok" and flat["success"] == "1"
    assert 0.3 < float(flat["time_to_goal_s"]) < 3.0
    assert steep["status"] == "stuck" and steep["success"] == "0"
    assert float(steep["progress_m"]) < 0.0 and float(steep["final_slip"]) > 0.9
    assert steep["time_to_goal_s"] == "nan" and "below stuck_speed" in steep["message"]
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_keep_traces_and_plots(tmp_path, capsys):
    from rover_sim.trace import read_trace

    out_csv = tmp_path / "mc.csv"
    rc, out, err = run_cli(capsys, "study", STUDIES / "monte_carlo.toml", "-o", out_csv,
                           "--keep-traces", "--plot", tmp_path / "mc.png")
    assert rc == 0, err
    rows = _read(out_csv)
    tr = read_trace(rows[0]["trace"])
    assert abs(float(np.max(tr["wheel_sinkage"])) - float(rows[0]["max_sinkage_m"])) < 1e-12
    assert (tmp_path / "mc.png").stat().st_size > 1000
    rc, out, err = run_cli(capsys, "study", STUDIES / "grid_2x3.toml", "-o", tmp_path / "g.csv",
                           "--plot", tmp_path / "g.png", "--plot-metric", "max_sinkage_m")
    assert rc == 0 and "plot of max_sinkage_m" in err
    rc, out, err = run_cli(capsys, "study", STUDIES / "grid_2x3.toml", "-o", tmp_path / "g.csv",
                           "--plot", tmp_path / "g2.png", "--plot-metric", "nope")
    assert rc == 2 and "plot_metric" in err and not (tmp_path / "g2.png").exists()


BASE = f'''[study]
name = "bad"
scenario = "{ROOT / 'scenarios' / 'single_wheel_slip_sweep.toml'}"
'''


@pytest.mark.parametrize("body, field", [
    (BASE + 'colour = "red"\n[grid]\n"sim.dt" = [0.001]\n', "study.colour"),
    (BASE + '[grid]\n"sim.dt" = [0.001]\n[extra]\nx = 1\n', "extra"),
    (BASE + '[grid]\n"sim.dt" = []\n', "grid.sim.dt"),
    ('cases = []\n' + BASE, "cases"),
    (BASE + '[grid]\n"sim.dtt" = [0.001, 0.002]\n', "grid.sim.dtt"),
    (BASE + '[grid]\n"soil.preset" = ["dry_sand", "quicksand"]\n', "grid.soil.preset"),
    (BASE + '[grid]\n"sim.dt" = [0.001, -1.0]\n', "grid.sim.dt"),
    (BASE + '[monte_carlo]\nsamples = 3\n[monte_carlo.vary]\n"soil.K" = { dist = "normal", mean = 0.01, std = -1.0 }\n',
     "monte_carlo.vary.soil.K.std"),
    (BASE + '[monte_carlo]\nsamples = 3\n[monte_carlo.vary]\n"soil.K" = { dist = "uniform", low = 0.02, high = 0.01 }\n',
     "monte_carlo.vary.soil.K.high"),
    (BASE + '[monte_carlo]\nsamples = 3\n[monte_carlo.vary]\n"soil.K" = { dist = "lognormal", median = 0.01, sigma = 0.0 }\n',
     "monte_carlo.vary.soil.K.sigma"),
    (BASE + '[monte_carlo]\nsamples = 3\n[monte_carlo.vary]\n"soil.K" = { dist = "cauchy", x = 1 }\n',
     "monte_carlo.vary.soil.K.dist"),
    (BASE + '[monte_carlo]\nsamples = 0\n[monte_carlo.vary]\n"soil.K" = { dist = "uniform", low = 0.01, high = 0.02 }\n',
     "monte_carlo.samples"),
    (BASE + 'metrics = ["distance", "happiness"]\n[grid]\n"sim.dt" = [0.001]\n', "study.metrics"),
    (BASE + 'plot_metric = "happiness"\n[grid]\n"sim.dt" = [0.001]\n', "study.plot_metric"),
    (BASE + 'user_metrics = ["no_such_module.fn"]\n[grid]\n"sim.dt" = [0.001]\n', "study.user_metrics[0]"),
    (BASE + 'user_metrics = ["study_metrics.nope"]\n[grid]\n"sim.dt" = [0.001]\n', "study.user_metrics[0]"),
])
def test_bad_study_exit_2_one_line_before_any_run(tmp_path, capsys, body, field):
    study = tmp_path / "bad.toml"
    shutil.copy(STUDIES / "study_metrics.py", tmp_path / "study_metrics.py")
    study.write_text(body)
    rc, out, err = run_cli(capsys, "study", study, "-o", tmp_path / "bad.csv")
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"rover-sim: {study}: {field}: "), lines[0]
    assert not (tmp_path / "bad.csv").exists() and out == ""  # no run started, nothing written


def test_jobs_and_scheduler_exclusive(tmp_path, capsys):
    rc, _, err = run_cli(capsys, "study", STUDIES / "grid_2x3.toml", "-o", tmp_path / "x.csv",
                         "--jobs", "2", "--scheduler", "tcp://127.0.0.1:1")
    assert rc == 2 and "--scheduler" in err and len(err.strip().splitlines()) == 1


def test_not_a_study_table_is_not_overwritten(tmp_path, capsys):
    other = tmp_path / "mine.csv"
    other.write_text("a,b\n1,2\n")
    rc, _, err = run_cli(capsys, "study", STUDIES / "grid_2x3.toml", "-o", other)
    assert rc == 2 and "not a study table" in err
    assert other.read_text() == "a,b\n1,2\n"


@pytest.mark.parametrize("v", [0.1, 1e-300, -2.5e17, 3, True, "dry_sand", 'say "hi"\\', [1, 2.5],
                               {"a": 1.0, "b": "x"}, float("inf")])
def test_values_reach_the_scenario_as_set_parses_them(v):
    from rover_sim.scenario import parse_value
    from rover_sim.study import _literal

    assert parse_value(_literal(v, ValueError)) == v


@pytest.mark.slow
def test_slope_slip_matches_steady_state_drawbar_pull(tmp_path, capsys):
    """The study's dynamic climbs against the single-wheel steady-state solver (an independent
    computation: no multibody, no integrator): climbing θ at constant speed needs each wheel's
    drawbar pull to carry W_w sin θ of a normal load W_w cos θ, i.e. DP(s)/N = tan θ; the slip
    solving it at the rover's mean wheel load (178 kg × 3.711 / 6 ≈ 110 N) should be the mean
    slip of the run.  The wheel loads differ (≈ 99 to 132 N), hence the tolerance."""
    study = tmp_path / "climb.toml"
    study.write_text(f"""
[study]
name = "climb"
scenario = "{ROOT / 'scenarios' / 'rocker_bogie_slope_20deg.toml'}"
set = ["sim.duration=8.0", 'soil.preset="mars_regolith"']
metrics = ["mean_slip", "progress"]
[grid]
"terrain.angle_deg" = [5.0, 10.0]
""")
    rc, _, err = run_cli(capsys, "study", study, "-o", tmp_path / "c.csv", "--jobs", "2")
    assert rc == 0, err
    slips = np.round(np.arange(0.05, 0.951, 0.025), 4)
    rc, out, err = run_cli(capsys, "wheel", "--soil", "mars_regolith", "--radius", "0.125",
                           "--width", "0.16", "--load", "110", "--gravity", "3.711",
                           "--slip", ",".join(f"{s:g}" for s in slips))
    assert rc == 0, err
    table = list(csv.DictReader(out.splitlines()))
    dp = np.array([float(r["drawbar_pull_N"]) / float(r["normal_load_N"]) for r in table])
    for r in _read(tmp_path / "c.csv"):
        need = np.tan(np.radians(float(r["terrain.angle_deg"])))
        s_ss = float(np.interp(need, dp, slips))  # dp rises with slip over this range
        assert r["status"] == "ok" and float(r["progress_m"]) > 0.25
        assert abs(float(r["mean_slip"]) - s_ss) < TOL["climb_slip"], (r, s_ss)
