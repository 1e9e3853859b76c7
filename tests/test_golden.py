"""Golden slip–sinkage traces (DESIGN §7): regression per channel, at physical tolerances.

Each case is a shortened scenario run (the overrides are in the case table and in the golden's
JSON sidecar) compared with its golden under ``tests/golden/`` by
:func:`rover_sim.testing.assert_matches_golden`.  Regenerate on purpose only, after checking that
the change is intended:

    ROVER_SIM_REGEN_GOLDEN=1 python -m pytest tests/test_golden.py
    python -m pytest -p tests.conftest_golden --regen-golden tests/test_golden.py   (same)

Also here: a 1 % change of a soil parameter (k_φ; μ for ``coulomb``, which has no soil) fails every
golden with a readable report; a 1e-10 change (a stand-in for round-off) passes far inside the
tolerances; the same run twice is bit-identical; a trace saved and loaded is identical.
"""
from __future__ import annotations

import json
import pathlib
import shutil

import numpy as np
import pytest

from contact_laws.soil import PRESETS
from rover_sim import testing as rt
from rover_sim.trace import read_trace, write_trace

ROOT = pathlib.Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "golden"
TESTBED = ROOT / "scenarios" / "single_wheel_slip_sweep.toml"
FLAT = ROOT / "scenarios" / "rocker_bogie_flat_sand.toml"
SLOPE = ROOT / "scenarios" / "rocker_bogie_slope_20deg.toml"
REGEN_CMD = "ROVER_SIM_REGEN_GOLDEN=1 python -m pytest tests/test_golden.py"

# name: (scenario, --law or None, --set overrides, soil preset of the scenario)
CASES: dict[str, tuple[pathlib.Path, str | None, list[str], str]] = {}
for _law in ("bekker", "elastoplastic", "coulomb"):
    for _tag, _s in (("skid30", -0.3), ("slip20", 0.2), ("slip60", 0.6)):
        CASES[f"testbed_{_law}_{_tag}"] = (TESTBED, _law, ["sim.duration=1.0", f"testbed.slip={_s}"],
                                           "azimi_2013")
CASES["rocker_bogie_flat_sand_bekker"] = (FLAT, None, ["sim.duration=3.0"], "mars_regolith")
CASES["rocker_bogie_slope_20deg_bekker"] = (SLOPE, None, ["sim.duration=3.0"], "dry_sand")

_RUNS: dict[str, dict] = {}


def _run(name: str, extra: tuple[str, ...] = ()) -> dict:
    scenario, law, sets, _ = CASES[name]
    return rt.run_scenario(scenario, [*sets, *extra], law)


def _cached(name: str) -> dict:
    if name not in _RUNS:
        _RUNS[name] = _run(name)
    return _RUNS[name]


def _perturbed(name: str, rel: float) -> tuple[str, ...]:
    """Overrides that change the case's decisive parameter by the factor (1 + rel)."""
    scenario, law, _, soil = CASES[name]
    if law == "coulomb":
        from contact_laws import get_law

        mu = next(p["default"] for p in get_law("coulomb").parameters() if p["name"] == "mu")
        return (f"contact.params.mu={mu * (1 + rel)!r}",)
    return (f"soil.k_phi={PRESETS[soil].k_phi * (1 + rel)!r}",)


def _extra(name: str) -> dict:
    scenario, law, sets, _ = CASES[name]
    return {"case": name, "regenerate": REGEN_CMD, "test": "tests/test_golden.py",
            "scenario_file": str(scenario.relative_to(ROOT)), "law_override": law,
            "overrides": sets}


# ------------------------------------------------------------------------------- the goldens
@pytest.mark.parametrize("name", list(CASES))
def test_golden(name):
    rep = rt.assert_matches_golden(_cached(name), GOLDEN / f"{name}.npz", extra=_extra(name))
    assert rep.passed
    assert 50 <= rep.n_samples <= 200


@pytest.mark.parametrize("name", list(CASES))
def test_golden_sidecar(name):
    side = json.loads((GOLDEN / f"{name}.json").read_text())
    g = read_trace(GOLDEN / f"{name}.npz")
    assert side["samples"] == g["time"].size and 50 <= side["samples"] <= 200
    assert side["tolerances"] == dict(rt.TOLERANCES)
    assert side["overrides"] == CASES[name][2]
    assert side["law"] == g["meta"]["law"] and side["law_params"] == g["meta"]["law_params"]
    assert side["config_sha256"] == rt.config_hash(g["meta"])
    assert {"rover_sim", "numpy", "pinocchio"} <= set(side["versions"])
    summ = side["summary"]
    assert summ["final_base_position_m"] == pytest.approx(g["base_position"][-1].tolist(), abs=0)
    wheels = [str(w) for w in g["wheel_names"]]
    assert list(summ["max_sinkage_m"]) == wheels
    assert [summ["max_sinkage_m"][w] for w in wheels] == pytest.approx(g["wheel_sinkage"].max(axis=0))
    assert side["regenerate"] == REGEN_CMD
    # playable: `rover-sim play tests/golden/<name>.npz` finds the rover
    assert (ROOT / g["meta"]["urdf"]).is_file(), g["meta"].get("urdf")


def test_golden_set_is_complete():
    """Every golden file belongs to a case and every case has its golden (no orphans)."""
    on_disk = {p.stem for p in GOLDEN.glob("*.npz") if not p.name.endswith(".obtained.npz")}
    assert on_disk == set(CASES)
    assert {p.stem for p in GOLDEN.glob("*.json")} == set(CASES)


# ------------------------------------------------------------------------- sensitivity margin
@pytest.mark.parametrize("name", list(CASES))
def test_one_percent_change_fails_with_a_readable_report(name, tmp_path):
    """k_φ (μ for coulomb) × 1.01 must fail, naming channel, wheel, first time and error, and
    leave the obtained trace next to (a copy of) the golden."""
    for suffix in (".npz", ".json"):
        shutil.copy(GOLDEN / f"{name}{suffix}", tmp_path / f"{name}{suffix}")
    golden = tmp_path / f"{name}.npz"
    trace = _run(name, _perturbed(name, 0.01))
    with pytest.raises(rt.GoldenMismatch) as info:
        rt.assert_matches_golden(trace, golden, regenerate=False)
    msg = str(info.value)
    rep = info.value.report
    assert rep is not None and not rep.passed
    first = rep.first_failure
    assert f"{first.channel}" in msg and first.label in msg
    assert "first outside tolerance at t = " in msg and "error" in msg
    # sinkage is what a soil change moves first; the per-wheel row names the wheel
    wheels = [str(w) for w in trace["wheel_names"]]
    failed = {(s.channel, s.label) for s in rep.failures}
    if CASES[name][1] != "coulomb":
        assert any(("wheel_sinkage", w) in failed for w in wheels)
        assert "soil.k_phi" in msg or "resolved.k_phi" in msg   # the configuration diff
    else:
        assert any(("wheel_force", w) in failed for w in wheels)
        assert "law_params.mu" in msg
    obtained = tmp_path / f"{name}.obtained.npz"
    assert obtained.is_file() and str(obtained) in msg
    assert read_trace(obtained)["time"].size == trace["time"].size   # the full trace, for plotting
    assert rt.REGEN_ENV in msg


@pytest.mark.parametrize("name", ["testbed_bekker_slip20", "testbed_elastoplastic_slip60",
                                  "rocker_bogie_flat_sand_bekker"])
def test_roundoff_sized_change_passes_far_inside(name):
    """A 1e-10 relative change of k_φ (far above round-off) stays ≥ 100 × inside every
    tolerance: the tolerances are not near machine precision."""
    rep = rt.compare_traces(_run(name, _perturbed(name, 1e-10)), GOLDEN / f"{name}.npz")
    assert rep.passed, rep.text()
    for s in rep.series:
        assert s.max_error <= 0.01 * s.tolerance, s.describe()


def test_tolerance_table():
    assert set(rt.TOLERANCES) == set(rt.UNITS)
    assert rt.TOLERANCES["wheel_sinkage"] == 1e-6 and rt.TOLERANCES["wheel_force"] == 1e-3
    for k, v in rt.TOLERANCES.items():
        assert 1e-7 <= v <= 1e-2, k       # physical resolution, nowhere near machine epsilon
    with pytest.raises(TypeError):
        rt.TOLERANCES["wheel_force"] = 1.0  # read-only


# ------------------------------------------------------------------------ determinism, I/O
@pytest.mark.parametrize("name", ["testbed_bekker_skid30", "testbed_elastoplastic_slip20",
                                  "testbed_coulomb_slip60", "rocker_bogie_flat_sand_bekker",
                                  "rocker_bogie_slope_20deg_bekker"])
def test_same_run_twice_is_bit_identical(name):
    a, b = _cached(name), _run(name)
    assert set(a) == set(b)
    for k in a:
        if k == "meta":
            continue
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]), k
    exact = rt.compare_traces(a, b, {k: 0.0 for k in rt.TOLERANCES})
    assert exact.passed and max(exact.channel_max().values()) == 0.0
    ma, mb = dict(a["meta"]), dict(b["meta"])
    assert ma == mb


def test_saved_and_loaded_trace_is_identical(tmp_path):
    a = _cached("rocker_bogie_slope_20deg_bekker")
    path = tmp_path / "t.npz"
    meta = {k: v for k, v in a["meta"].items() if k != "schema_version"}
    write_trace(path, {k: v for k, v in a.items() if k != "meta"}, meta)
    b = read_trace(path)
    assert set(b) == set(a)
    for k in a:
        if k != "meta":
            assert b[k].dtype == a[k].dtype and b[k].shape == a[k].shape and np.array_equal(a[k], b[k]), k
    assert b["meta"] == a["meta"]
    # a golden written and read back is the thinned trace, exactly
    g = rt.write_golden(a, tmp_path / "g.npz")
    th = rt.thin(a, 200, rt.GOLDEN_KEYS)
    gb = read_trace(g)
    for k in rt.GOLDEN_KEYS:
        assert np.array_equal(gb[k], th[k]) and gb[k].dtype == th[k].dtype, k
    assert rt.compare_traces(a, g, {k: 0.0 for k in rt.TOLERANCES}).passed


# ----------------------------------------------------------------------- the regeneration flag
def test_regeneration_flag_and_missing_golden(tmp_path, monkeypatch):
    a = _cached("testbed_coulomb_slip20")
    golden = tmp_path / "sub" / "case.npz"
    monkeypatch.delenv(rt.REGEN_ENV, raising=False)
    with pytest.raises(rt.GoldenMissing, match=rt.REGEN_ENV):
        rt.assert_matches_golden(a, golden)
    assert not golden.exists()
    monkeypatch.setenv(rt.REGEN_ENV, "1")
    with pytest.warns(UserWarning, match="regenerated golden"):
        rep = rt.assert_matches_golden(a, golden)
    assert rep.passed and golden.is_file() and golden.with_suffix(".json").is_file()
    monkeypatch.setenv(rt.REGEN_ENV, "0")
    assert rt.assert_matches_golden(a, golden).passed
    # a mismatch leaves <name>.obtained.npz; the next passing run removes it
    b = dict(a)
    b["wheel_sinkage"] = a["wheel_sinkage"] + 2e-6
    with pytest.raises(rt.GoldenMismatch, match="wheel_sinkage of wheel: first outside tolerance"):
        rt.assert_matches_golden(b, golden)
    obtained = tmp_path / "sub" / "case.obtained.npz"
    assert obtained.is_file()
    rt.assert_matches_golden(a, golden)
    assert not obtained.exists()
    # within a loosened tolerance it passes
    assert rt.assert_matches_golden(b, golden, {"wheel_sinkage": 1e-5}).passed


def test_run_scenario_meta_is_what_the_cli_writes_and_plays_back(tmp_path):
    """run_scenario's meta is the CLI's (one builder: rover_sim.trace.run_meta) plus the overrides,
    so a trace made through rover_sim.testing can be played back like a `rover-sim run` trace."""
    from rover_sim import playback

    scen = ROOT / "scenarios" / "rocker_bogie_flat_sand.toml"
    T = rt.run_scenario(scen, overrides=["sim.duration=0.05"])
    meta = T["meta"]
    assert meta["overrides"] == ["sim.duration=0.05"] and meta["urdf"].endswith("rocker_bogie.urdf")
    assert {"joints", "floating", "wheel_joints", "versions", "law_params"} <= set(meta)
    path = tmp_path / "t.npz"
    write_trace(path, {k: v for k, v in T.items() if k != "meta"}, meta)
    info = playback.export_html(path, tmp_path / "t.html")
    assert (tmp_path / "t.html").stat().st_size > 0 and info is not None
