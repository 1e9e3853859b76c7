"""Studies: many runs of one scenario's variations, on local processes or a Dask cluster.

A study file (TOML) names a base scenario and how it varies; every variation is a set of
``--set`` assignments (dotted keys, :func:`rover_sim.scenario.apply_override`: the one override
machinery) applied to the scenario's parsed TOML::

    [study]
    name = "slope_x_soil"                           # required: letters, digits, _ - .
    scenario = "../rocker_bogie_slope_20deg.toml"   # required, relative to this file
    set = ["sim.duration=6"]                        # optional: overrides of every run (--set syntax)
    metrics = ["progress", "mean_slip"]             # optional: default every built-in metric
                                                    #   (time_to_goal only with goal_distance)
    user_metrics = ["my_metrics.peak_torque"]       # optional: Python dotted paths (below)
    goal_distance = 0.3                             # m, optional: success = progress >= it
    stuck_speed = 0.005                             # m/s: slower progress over the window = stuck
    stuck_window = 1.0                              # s: the last part of the run that is judged
    plot_metric = "progress"                        # optional: the metric `--plot` draws

    [grid]                                # the full product, the last key varying fastest
    "terrain.angle_deg" = [0, 10, 20]
    "soil.preset" = ["dry_sand", "mars_regolith"]

    # or a list of cases:                 [[cases]]  "soil.preset" = "dry_sand"  "sim.dt" = 5e-4
    # or Monte Carlo:
    [monte_carlo]
    samples = 50
    seed = 1                              # numpy default_rng(seed): the same samples every time
    [monte_carlo.vary]
    "soil.friction_angle_deg" = { dist = "normal", mean = 30.8, std = 2.4 }
    "soil.cohesion" = { dist = "lognormal", median = 1100.0, sigma = 0.5 }   # or mu = ln median
    "soil.K" = { dist = "uniform", low = 0.0097, high = 0.0131 }

Keys may be quoted dotted strings (``"commands[0].value"``) or plain TOML nesting
(``terrain.angle_deg = [...]`` under ``[grid]``).  A value is any TOML value, written into the
scenario as the TOML literal ``--set`` would parse to it.  Samples are drawn key by key in the
order written: ``rng.uniform(low, high, N)``, ``rng.normal(mean, std, N)``,
``rng.lognormal(mu, sigma, N)`` (``x = exp(mu + sigma ξ)``, ξ standard normal, median ``e^mu``).

Everything is checked before the first run: unknown keys, an empty variation, distribution
parameters (low < high, std > 0, sigma > 0, median > 0), metric names, ``plot_metric`` (against
the built-in columns when there are no user metrics), user metric paths (they are imported), and every variation's scenario is validated and built (:func:`build`: model,
terrain, law), so a bad file is one :class:`StudyError` line naming the study file and the field.

Metrics of a run (sampled at the scenario's record rate, as :class:`rover_sim.run.RunStats`,
whose figures the ``run`` summary prints):

- ``distance`` [m]: the base path length Σ‖Δp_xy‖; ``progress`` [m]: Σ Δp·f, the displacement
  along the rover's horizontal forward direction f (the base's forward rotated by its attitude)
  at the previous record, negative when it slides back; ``mean_speed`` [m/s]: distance/duration;
- ``mean_slip``: the mean slip of the wheels in contact after the first 10 % (RunStats);
  ``final_slip``: the mean slip of the wheels in contact at the last record;
- ``max_sinkage`` [m], per wheel (``max_sinkage_m:<wheel>``) and over all (``max_sinkage_m``);
  ``final_sinkage`` [m], per wheel at the last record;
- ``energy`` [J]: actuator energy ∫ max(τ·v, 0) dt plus the work of prescribed motions;
- ``success`` (1/0): progress reached ``goal_distance`` (without a goal: the run was not
  stuck); ``time_to_goal`` [s]: the first record with progress >= ``goal_distance`` (linear
  between records; NaN when never);
- ``status``: ``ok``; ``stuck`` (progress over the last ``stuck_window`` s, at most half the run,
  slower than ``stuck_speed``, and the goal not reached); ``diverged`` (the divergence check,
  or forces beyond :func:`rover_sim.testbed.force_limit`); ``failed`` (any other error, a user
  metric's too); the reason in ``message``.

A user metric ``package.module.function`` (the study file's directory is on ``sys.path``) is
called as ``function(result)`` with a :class:`RunResult` (scenario, run, trace, metrics) and
returns a number (column: the function's name) or a mapping of column names to numbers.

Execution: Dask is the engine (`distributed`_: ``LocalCluster(n_workers=N,
threads_per_worker=1, processes=True)`` for ``--jobs N``, ``Client(address)`` for
``--scheduler``).  Workers are long-lived processes: their start-up is paid once, not per run.
Local workers are forked from a ``multiprocessing`` forkserver that imported rover_sim and
loaded the base scenario's kernels once (:func:`prestart`, started before the study is checked,
so that this runs on the other core meanwhile); where the platform has no forkserver they are
spawned.  The workers of a ``--scheduler`` cluster are asked to load the same kernels
(:func:`prewarm`, in the background) while the study is checked.  Each run is a fresh,
deterministic simulation: the same study gives the same table on any of them, row for row (wall
times aside).

The table (CSV, and Parquet when pyarrow imports): one row per run in case order, columns
``case, <varied keys>, status, <metrics>, <user metrics>, message, wall_s, [trace], hash``.
``hash`` is the SHA-256 of the case's validated scenario (:meth:`Scenario.as_dict`, soil
resolved), the metric settings, rover_sim's version and its physics sources (:func:`code_hash`):
a rerun keeps the rows whose hash is a case's and runs the others.  The CSV is rewritten atomically
(:func:`rover_sim.fileio.atomic_write`) as runs finish, at most once every ``TABLE_EVERY_S``, and
with every row (and the Parquet) when the study ends or is interrupted (Ctrl-C, SIGTERM), so an
interrupted study keeps every finished row; a study killed outright (SIGKILL) loses at most the
last second's rows, which a rerun runs again.

.. _distributed: https://distributed.dask.org/en/stable/
"""
from __future__ import annotations

import copy
import csv
import hashlib
import importlib
import io
import itertools
import json
import math
import os
import re
import sys
import threading
import time
import tomllib
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .fileio import InputError

TABLE_EVERY_S = 1.0     # s: the results table is rewritten at most this often while runs finish
STUDY_KEYS = ("name", "scenario", "set", "metrics", "user_metrics", "goal_distance",
              "stuck_speed", "stuck_window", "plot_metric")
TOP = ("study", "grid", "cases", "monte_carlo")
METRICS = ("distance", "progress", "mean_speed", "mean_slip", "final_slip", "max_sinkage",
           "final_sinkage", "energy", "success", "time_to_goal")
DISTS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("mu", "sigma")}
STATUSES = ("ok", "stuck", "diverged", "failed")


class StudyError(InputError):
    """A bad study file: one line ``"<study file>: <field>: <problem>"`` (exit 2)."""


@dataclass(frozen=True)
class Case:
    index: int
    values: tuple[tuple[str, Any], ...]       # (dotted key, value) of this variation
    raw: Mapping[str, Any] = field(repr=False)  # the scenario's TOML after every override
    hash: str = ""


@dataclass(frozen=True)
class Study:
    file: str
    name: str
    scenario: str                 # the base scenario file
    kind: str                     # grid | cases | monte_carlo
    keys: tuple[str, ...]         # the varied dotted keys, in the file's order
    cases: tuple[Case, ...]
    metrics: tuple[str, ...]
    user_metrics: tuple[str, ...]
    settings: Mapping[str, Any]   # goal_distance, stuck_speed, stuck_window
    plot_metric: str | None = None
    shape: tuple[int, ...] = ()   # grid: values per key


@dataclass
class RunResult:
    """What a user metric receives: the validated scenario, its :class:`~rover_sim.run.Run`,
    the recorded :class:`~rover_sim.run.Trace` and the built-in metrics of the row."""

    scenario: Any
    run: Any
    trace: Any
    metrics: dict[str, Any]


# --------------------------------------------------------------------------------- reading
def _literal(v: Any, err: Callable[[str], Exception]) -> str:
    """The TOML literal that ``--set`` parses back to ``v`` (repr of a float round-trips)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_literal(x, err) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_literal(x, err)}" for k, x in v.items()) + "}"
    raise err(f"a {type(v).__name__} value cannot be a scenario value")


def _flatten(table: Mapping[str, Any], leaf: Callable[[Any], bool], prefix: str = "") -> list:
    """(dotted key, value) pairs of a table whose nesting spells keys (``terrain.angle_deg``)."""
    out = []
    for k, v in table.items():
        key_ = f"{prefix}{k}"
        if isinstance(v, dict) and not leaf(v):
            if not v:
                out.append((key_, v))
            out += _flatten(v, leaf, key_ + ".")
        else:
            out.append((key_, v))
    return out


def _number(tab: Mapping[str, Any], name: str, err, where: str, default=None, lo=None,
            open_lo=False) -> float | None:
    v = tab.get(name, default)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise err(f"{where}{name}", f"must be a finite number, got {v!r}")
    if lo is not None and (v <= lo if open_lo else v < lo):
        raise err(f"{where}{name}", f"must be {'>' if open_lo else '>='} {lo:g}, got {v!r}")
    return float(v)


def load_study(path: str | os.PathLike) -> Study:
    """Read and check a study file, then validate and build every variation's scenario."""
    from .fileio import max_bytes, read_text

    path = os.fspath(path)
    try:
        raw = tomllib.loads(read_text(path, "file", max_bytes("scenario")))
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(path, "toml", f"invalid TOML ({exc})") from None

    def err(field_name: str, problem: str) -> StudyError:
        return StudyError(path, field_name, problem)

    for k in raw:
        if k not in TOP:
            raise err(k, f"unknown key (known: {', '.join(TOP)})")
    st = raw.get("study")
    if not isinstance(st, dict):
        raise err("study", "missing table [study]")
    for k in st:
        if k not in STUDY_KEYS:
            raise err(f"study.{k}", f"unknown key (known: {', '.join(STUDY_KEYS)})")
    name = st.get("name")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.\-]+", name):
        raise err("study.name", f"required: a string of letters, digits, '_', '-', '.', got {name!r}")
    scn_rel = st.get("scenario")
    if not isinstance(scn_rel, str) or not scn_rel:
        raise err("study.scenario", "required: the base scenario file, relative to the study file")
    study_dir = os.path.dirname(os.path.abspath(path))
    scn_path = os.path.normpath(os.path.join(study_dir, scn_rel))
    base_set = st.get("set", [])
    if not isinstance(base_set, list) or not all(isinstance(s, str) for s in base_set):
        raise err("study.set", "must be an array of \"KEY=VALUE\" strings (as --set)")
    metrics = _metrics(st, err)
    settings = {"goal_distance": _number(st, "goal_distance", err, "study.", None, 0.0, True),
                "stuck_speed": _number(st, "stuck_speed", err, "study.", 0.005, 0.0),
                "stuck_window": _number(st, "stuck_window", err, "study.", 1.0, 0.0, True)}
    if "time_to_goal" in metrics and settings["goal_distance"] is None and "metrics" in st:
        raise err("study.metrics", "time_to_goal needs study.goal_distance")
    users = st.get("user_metrics", [])
    if not isinstance(users, list) or not all(isinstance(u, str) for u in users):
        raise err("study.user_metrics", "must be an array of Python dotted paths (module.function)")
    for i, u in enumerate(users):
        _user_metric(u, study_dir, lambda p, i=i: err(f"study.user_metrics[{i}]", p))
    kind, keys, variations, shape = _variations(raw, err)
    plot_metric = st.get("plot_metric")
    if plot_metric is not None and (not isinstance(plot_metric, str) or not plot_metric):
        raise err("study.plot_metric", f"must be a column name, got {plot_metric!r}")
    if "metrics" not in st and settings["goal_distance"] is None:
        metrics = tuple(m for m in metrics if m != "time_to_goal")   # it would be NaN throughout
    base = _base_raw(scn_path, base_set, err)
    cases, wheels = _cases(path, scn_path, base, variations, kind, metrics, users, settings)
    if plot_metric is not None and not users:
        known = ["status", "success", "wall_s", *metric_columns(metrics, wheels)]
        if plot_metric not in known:
            raise err("study.plot_metric", f"no such column {plot_metric!r} (columns: {', '.join(known)})")
    return Study(path, name, scn_path, kind, keys, tuple(cases), metrics, tuple(users),
                 settings, plot_metric, shape)


def _metrics(st: Mapping[str, Any], err) -> tuple[str, ...]:
    m = st.get("metrics", list(METRICS))
    if not isinstance(m, list) or not m or not all(isinstance(x, str) for x in m):
        raise err("study.metrics", f"must be a non-empty array of metric names ({', '.join(METRICS)})")
    for x in m:
        if x not in METRICS:
            raise err("study.metrics", f"unknown metric {x!r} (known: {', '.join(METRICS)}; "
                      "others through study.user_metrics)")
    return tuple(dict.fromkeys(m))


def _user_metric(dotted: str, study_dir: str, err) -> Callable:
    """Import ``package.module.function`` (or ``module:function``), the study's directory on
    the path; any failure is ``err(problem)``."""
    mod_name, sep, fn_name = dotted.partition(":") if ":" in dotted else dotted.rpartition(".")
    if not mod_name or not fn_name or not sep:
        raise err(f"{dotted!r} is not a dotted path module.function")
    if study_dir not in sys.path:
        sys.path.insert(0, study_dir)
    try:
        fn = getattr(importlib.import_module(mod_name), fn_name)
    except Exception as exc:  # noqa: BLE001 - any import failure is the user's file
        raise err(f"cannot import {dotted!r} ({type(exc).__name__}: {' '.join(str(exc).split())})") from None
    if not callable(fn):
        raise err(f"{dotted!r} is not callable")
    return fn


def _variations(raw: Mapping[str, Any], err):
    """(kind, keys, list of [(key, value), ...] per case, grid shape)."""
    given = [k for k in ("grid", "cases", "monte_carlo") if k in raw]
    if len(given) != 1:
        raise err(given[1] if given else "grid", "give exactly one of [grid], [[cases]], "
                  "[monte_carlo]" + (f" (got {', '.join(given)})" if given else ""))
    kind = given[0]
    if kind == "grid":
        if not isinstance(raw["grid"], dict) or not raw["grid"]:
            raise err("grid", "empty: give at least one key = [values]")
        pairs = _flatten(raw["grid"], lambda v: False)
        for k, v in pairs:
            if not isinstance(v, list) or not v:
                raise err(f"grid.{k}", "empty variation: give a non-empty array of values"
                          if isinstance(v, (list, dict)) else f"must be an array of values, got {v!r}")
        keys = tuple(k for k, _ in pairs)
        combos = itertools.product(*(v for _, v in pairs))
        return kind, keys, [list(zip(keys, c)) for c in combos], tuple(len(v) for _, v in pairs)
    if kind == "cases":
        items = raw["cases"]
        if not isinstance(items, list) or not items:
            raise err("cases", "empty variation: give at least one [[cases]] table")
        out, keys = [], {}
        for i, c in enumerate(items):
            if not isinstance(c, dict) or not c:
                raise err(f"cases[{i}]", "empty case: give at least one key = value")
            pairs = _flatten(c, lambda v: False)
            out.append(pairs)
            keys.update((k, None) for k, _ in pairs)
        return kind, tuple(keys), out, ()
    return ("monte_carlo",) + _monte_carlo(raw["monte_carlo"], err)


def _monte_carlo(mc: Any, err):
    if not isinstance(mc, dict):
        raise err("monte_carlo", "must be a table")
    for k in mc:
        if k not in ("samples", "seed", "vary"):
            raise err(f"monte_carlo.{k}", "unknown key (known: samples, seed, vary)")
    n, seed = mc.get("samples"), mc.get("seed", 0)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise err("monte_carlo.samples", f"required: an integer >= 1, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise err("monte_carlo.seed", f"must be an integer >= 0, got {seed!r}")
    vary = mc.get("vary")
    if not isinstance(vary, dict) or not vary:
        raise err("monte_carlo.vary", "empty variation: give key = { dist = ..., ... } tables")
    rng = np.random.default_rng(seed)
    keys, columns = [], []
    for k, spec in _flatten(vary, lambda v: "dist" in v):
        where = f"monte_carlo.vary.{k}"
        if not isinstance(spec, dict) or "dist" not in spec:
            raise err(where, "must be a table { dist = \"uniform\" | \"normal\" | \"lognormal\", ... }")
        columns.append(_draw(spec, rng, n, where, err))
        keys.append(k)
    return tuple(keys), [[(k, float(col[i])) for k, col in zip(keys, columns)] for i in range(n)], ()


def _draw(spec: Mapping[str, Any], rng, n: int, where: str, err) -> np.ndarray:
    dist = spec["dist"]
    if dist not in DISTS:
        raise err(f"{where}.dist", f"unknown distribution {dist!r} (known: {', '.join(DISTS)})")
    spec = dict(spec)
    if dist == "lognormal" and "median" in spec:
        if "mu" in spec:
            raise err(where, "give mu or median, not both")
        med = _number(spec, "median", err, where + ".", lo=0.0, open_lo=True)
        if med is None:
            raise err(f"{where}.median", "required")
        spec["mu"] = math.log(med)
        del spec["median"]
    allowed = ("dist",) + DISTS[dist]
    for k in spec:
        if k not in allowed:
            raise err(f"{where}.{k}", f"unknown key for {dist} (known: {', '.join(allowed[1:])}"
                      + (", or median instead of mu" if dist == "lognormal" else "") + ")")
    a, b = (_number(spec, p, err, where + ".") for p in DISTS[dist])
    for p, x in zip(DISTS[dist], (a, b)):
        if x is None:
            raise err(f"{where}.{p}", f"required for {dist}")
    if dist == "uniform":
        if not a < b:
            raise err(f"{where}.high", f"must be > low ({a:g}), got {b:g}")
        return rng.uniform(a, b, n)
    if not b > 0.0:
        raise err(f"{where}.{DISTS[dist][1]}", f"must be > 0, got {b:g}")
    return rng.normal(a, b, n) if dist == "normal" else rng.lognormal(a, b, n)


def _base_raw(scn_path: str, base_set: Sequence[str], err) -> dict:
    """The base scenario's TOML with ``study.set`` applied, validated as a scenario."""
    from .scenario import ScenarioError, load_scenario

    try:
        scn = load_scenario(scn_path, base_set)
    except (ScenarioError, InputError) as exc:
        raise err("study.scenario" if not base_set else "study.set", str(exc)) from None
    return dict(scn.raw)


def metric_columns(metrics: Sequence[str], wheels: Sequence[str]) -> list[str]:
    """The table columns of the built-in ``metrics`` for a rover with these wheels."""
    per = {"distance": ["distance_m"], "progress": ["progress_m"], "mean_speed": ["mean_speed_m_s"],
           "mean_slip": ["mean_slip"], "final_slip": ["final_slip"], "energy": ["energy_J"],
           "max_sinkage": ["max_sinkage_m"] + [f"max_sinkage_m:{w}" for w in wheels],
           "final_sinkage": [f"final_sinkage_m:{w}" for w in wheels],
           "time_to_goal": ["time_to_goal_s"], "success": []}
    return [c for m in metrics for c in per[m]]


def _cases(path, scn_path, base, variations, kind, metrics, users, settings):
    """The validated and built cases, and the first one's wheel names."""
    from .scenario import ScenarioError, apply_override, build, scenario_from_dict
    from .cli import _bad_input

    bad = _bad_input()
    where = {"grid": "grid.{k}", "cases": "cases[{i}].{k}", "monte_carlo": "monte_carlo.vary.{k}"}[kind]
    out, wheels = [], []
    for i, pairs in enumerate(variations):
        raw = copy.deepcopy(base)
        label = ", ".join(f"{k}={v!r}" for k, v in pairs)
        for k, v in pairs:
            field_name = where.format(i=i, k=k)
            text = _literal(v, lambda p: StudyError(path, field_name, p))
            try:
                apply_override(raw, f"{k}={text}", scn_path)
            except ScenarioError as exc:
                raise StudyError(path, field_name, f"case {i}: {exc}") from None
        try:
            scn = scenario_from_dict(raw, scn_path)
            r = build(scn)  # model, terrain, law: what a worker would fail on first
        except bad as exc:
            field_name = _blame(exc, pairs, where, i)
            raise StudyError(path, field_name, f"case {i} ({label}): {exc}") from None
        out.append(Case(i, tuple(pairs), raw, _hash(scn, metrics, users, settings)))
        wheels = wheels or [w.name for w in r.sim.model.wheels]
    return out, wheels


def _blame(exc: Exception, pairs, where: str, i: int) -> str:
    """The varied key a scenario error is about (its field), else the first varied key."""
    f = getattr(exc, "field", "") or ""
    for k, _ in pairs:
        if f == k or f.startswith(k + ".") or k.startswith(f + ".") and f:
            return where.format(i=i, k=k)
    return where.format(i=i, k=pairs[0][0]) if pairs else "study.scenario"


# modules that cannot change a run's numbers: editing them keeps a study's rows
_NOT_PHYSICS = ("cli.py", "study.py", "_study_preload.py", "plotting.py", "playback.py",
                "testing.py", "fit.py", "conditions.py")
_CODE: list[str] = []


def code_hash() -> str:
    """SHA-256 of the sources of rover_sim and contact_laws that make a run (not the CLI,
    plots, playback, fitting): an edited law or integrator changes every row's hash."""
    if not _CODE:
        h = hashlib.sha256()
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        for pkg in ("contact_laws", "rover_sim"):
            d = os.path.join(root, pkg)
            for f in sorted(os.listdir(d)):
                if f.endswith(".py") and f not in _NOT_PHYSICS:
                    with open(os.path.join(d, f), "rb") as fh:
                        h.update(f"{pkg}/{f}".encode() + b"\0" + fh.read())
        _CODE.append(h.hexdigest())
    return _CODE[0]


def _hash(scn, metrics, users, settings) -> str:
    from . import __version__
    from .trace import json_default

    blob = json.dumps({"scenario": scn.as_dict(), "metrics": list(metrics), "user": list(users),
                       "settings": dict(settings), "version": __version__, "code": code_hash()},
                      sort_keys=True, default=json_default)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ------------------------------------------------------------------------- one run (worker)
def _forward_world(q: np.ndarray, f_b: np.ndarray, floating: bool) -> np.ndarray:
    """The rover's horizontal forward direction in the world (unit; a floating base's
    quaternion (x, y, z, w) rotates the base-frame forward f_b: f = f_b + 2w u×f_b + 2u×(u×f_b))."""
    f = f_b
    if floating:
        u, w = q[3:6], q[6]
        t = 2.0 * np.cross(u, f_b)
        f = f_b + w * t + np.cross(u, t)
    f = np.array([f[0], f[1], 0.0])
    n = np.linalg.norm(f)
    return f / n if n > 1e-12 else f


class Motion:
    """Observer of a study run: progress along the heading, and the last record's slip and
    sinkage, on :class:`rover_sim.run.RunStats`'s record schedule (module docstring)."""

    def start(self, r, data) -> None:
        sim = r.sim
        self.every, self.n_rec = int(r.record_every), r.n_steps // int(r.record_every) + 1
        self._floating, self._f_b = sim.model.floating, np.asarray(sim.model.forward, float)
        self.t: list[float] = []
        self.progress: list[float] = []
        self._p = self._f = None
        self.slip = self.sinkage = self.on = None

    def after_step(self, r, data) -> bool:
        if (data.k - 1) % self.every:
            return False
        cs, q = data.contact, data.q_prev
        p = q[:3].copy() if self._floating else cs.W_p_O.mean(axis=0)
        s = self.progress[-1] + float(np.dot(p - self._p, self._f)) if self.progress else 0.0
        self._p, self._f = p, _forward_world(q, self._f_b, self._floating)
        self.t.append(float(data.t_prev))
        self.progress.append(s)
        self.slip, self.sinkage = cs.slip.copy(), cs.z.copy()
        self.on = np.asarray(cs.in_contact, bool).copy()
        return len(self.t) == self.n_rec

    def rate(self, window: float) -> tuple[float, float]:
        """Progress per second over the last ``window`` s (at most half the run) and that span."""
        t, s = np.asarray(self.t), np.asarray(self.progress)
        if t.size < 2:
            return float("nan"), 0.0
        w = min(window, 0.5 * (t[-1] - t[0]))
        if w <= 0.0:
            return float("nan"), 0.0
        return float((s[-1] - np.interp(t[-1] - w, t, s)) / w), w

    def time_to(self, goal: float) -> float:
        s = np.asarray(self.progress)
        hit = np.flatnonzero(s >= goal)
        if not hit.size:
            return float("nan")
        j = int(hit[0])
        if j == 0:
            return self.t[0]
        return float(np.interp(goal, [s[j - 1], s[j]], [self.t[j - 1], self.t[j]]))


def _builtin(st, mo: Motion, names: Sequence[str], wheels: Sequence[str], settings, duration) -> dict:
    """The metric columns of a finished run (module docstring), in METRICS' order."""
    goal = settings["goal_distance"]
    final_on = mo.slip[mo.on] if mo.on is not None and mo.on.any() else np.array([])
    vals: dict[str, Any] = {}
    for n in names:
        if n == "distance":
            vals["distance_m"] = st.path
        elif n == "progress":
            vals["progress_m"] = mo.progress[-1] if mo.progress else float("nan")
        elif n == "mean_speed":
            vals["mean_speed_m_s"] = st.path / max(duration, 1e-12)
        elif n == "mean_slip":
            vals["mean_slip"] = st.mean_slip
        elif n == "final_slip":
            vals["final_slip"] = float(final_on.mean()) if final_on.size else float("nan")
        elif n == "max_sinkage":
            vals["max_sinkage_m"] = float(np.max(st.max_sinkage))
            vals.update((f"max_sinkage_m:{w}", float(z)) for w, z in zip(wheels, st.max_sinkage))
        elif n == "final_sinkage":
            vals.update((f"final_sinkage_m:{w}", float(z)) for w, z in zip(wheels, mo.sinkage))
        elif n == "energy":
            vals["energy_J"] = st.energy_J + st.row_work_J
        elif n == "time_to_goal":
            vals["time_to_goal_s"] = mo.time_to(goal) if goal is not None else float("nan")
    return vals


def _judge(mo: Motion, settings) -> tuple[str, int, str]:
    """(status, success, message) of a run that ended without an error."""
    goal = settings["goal_distance"]
    prog = mo.progress[-1] if mo.progress else float("nan")
    if goal is not None and prog >= goal:
        return "ok", 1, ""
    rate, w = mo.rate(settings["stuck_window"])
    if rate == rate and rate < settings["stuck_speed"]:
        return "stuck", 0, (f"progress {rate * 1e3:+.2f} mm/s over the last {w:g} s, below "
                            f"stuck_speed {settings['stuck_speed'] * 1e3:g} mm/s")
    if goal is not None:
        return "ok", 0, f"goal not reached: progress {prog:.3f} m < goal_distance {goal:g} m"
    return "ok", 1, ""


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: " + " ".join(str(exc).split())[:400]


def run_case(task: Mapping[str, Any]) -> dict[str, Any]:
    """One run of a study, in a worker: never raises; returns the row's values (metrics,
    user metrics, status, success, message, wall_s, trace)."""
    from .run import RunStats, TraceRecorder, run, warm_up
    from .scenario import build, scenario_from_dict
    from .simulator import SimulationDiverged
    from .testbed import excess_message, force_limit

    t0, warm = time.perf_counter(), 0.0
    out: dict[str, Any] = {"status": "failed", "success": 0, "message": "", "trace": ""}
    settings = task["settings"]
    try:
        scn = scenario_from_dict(task["raw"], task["file"])
        r = build(scn)
        sim = r.sim
        warm = warm_up(sim, r.q0, r.v0)   # the first run of a worker compiles or loads kernels
        st, mo = RunStats(force_limit(sim)), Motion()
        rec = TraceRecorder() if task["user_metrics"] or task["trace"] else None
        try:
            run(r, [st, mo] + ([rec] if rec else []))
        except SimulationDiverged as exc:
            out.update(status="diverged", message=_one_line(exc))
            return out
        if st.excess is not None:
            what, t, value = st.excess
            out.update(status="diverged", message=f"at t = {t:.6g} s: "
                       + excess_message(what, value, force_limit(sim)))
            return out
        wheels = [w.name for w in sim.model.wheels]
        metrics = _builtin(st, mo, task["metrics"], wheels, settings, r.duration)
        out.update(metrics)
        status, success, msg = _judge(mo, settings)
        out.update(status=status, success=success, message=msg)
        trace = rec.result() if rec else None
        for dotted in task["user_metrics"]:
            fn = _user_metric(dotted, task["study_dir"], lambda p: RuntimeError(p))
            try:
                value = fn(RunResult(scn, r, trace, dict(metrics)))
                out.update(_user_columns(dotted, value))
            except Exception as exc:  # noqa: BLE001 - a failing user metric is a failed row
                out.update(status="failed", success=0, message=f"user metric {dotted}: {_one_line(exc)}")
                return out
        if task["trace"]:
            _write_trace(task["trace"], scn, r, trace)
            out["trace"] = task["trace"]
    except Exception as exc:  # noqa: BLE001 - a failing run is a row, never the end of the study
        out.update(status="failed", success=0, message=_one_line(exc))
    finally:  # the run's own time: the kernels' compile or cache load is the worker's, once
        out["wall_s"] = time.perf_counter() - t0 - warm
    return out


def _user_columns(dotted: str, value: Any) -> dict[str, float]:
    name = re.split(r"[.:]", dotted)[-1]
    if isinstance(value, Mapping):
        return {str(k): float(v) for k, v in value.items()}
    return {name: float(value)}


def _write_trace(path: str, scn, r, trace) -> None:
    from .cli import _terrain_sample
    from .trace import run_meta, write_trace

    channels = dict(trace.channels)
    channels["wheel_names"] = np.array(trace.wheel_names)
    if trace.body_names:
        channels["body_names"] = np.array(trace.body_names)
    channels.update(_terrain_sample(scn, r.sim, r.q0, channels))
    write_trace(path, channels, run_meta(scn, r, trace, []))


# ----------------------------------------------------------------------------------- table
FIXED = ("status", "success", "message", "trace", "wall_s")


def cell(v: Any) -> str:
    """A table cell: floats by repr (they read back to the same number), NaN as ``nan``."""
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return "nan" if v != v else repr(v)
    if isinstance(v, str):
        return v
    return json.dumps(v)


@dataclass(frozen=True)
class Outputs:
    csv: str
    parquet: str | None        # None when pyarrow does not import
    traces: str                # directory of --keep-traces


def outputs(study: Study, output: str | None) -> Outputs:
    csv_path = output or f"{study.name}.csv"
    stem = csv_path[:-4] if csv_path.lower().endswith(".csv") else csv_path
    try:
        import pyarrow  # noqa: F401
        pq: str | None = stem + ".parquet"
    except ImportError:
        pq = None
    return Outputs(csv_path, pq, stem + "_traces")


def columns(study: Study, rows: Sequence[Mapping[str, str]], keep_traces: bool) -> list[str]:
    """``case, <varied keys>, status, success, <metrics>, <user metrics>, message, wall_s,
    [trace], hash``: the run outputs in the order the rows (by case) first give them."""
    extra: dict[str, None] = {}
    skip = set(FIXED) | {"case", "hash"} | set(study.keys)
    for r in rows:
        extra.update((k, None) for k in r if k not in skip)
    return (["case", *study.keys, "status", "success", *extra, "message", "wall_s"]
            + (["trace"] if keep_traces or any(r.get("trace") for r in rows) else []) + ["hash"])


def write_table(study: Study, out: Outputs, rows: Mapping[int, Mapping[str, str]],
                keep_traces: bool, parquet: bool = True) -> None:
    """The CSV (and Parquet, unless ``parquet`` is False) of the rows so far, in case order, all
    or nothing."""
    from .fileio import all_or_nothing, atomic_write

    ordered = [rows[i] for i in sorted(rows)]
    cols = columns(study, ordered, keep_traces)
    buf = io.StringIO()
    w = csv.DictWriter(buf, cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(ordered)
    text = buf.getvalue()

    def _csv(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)

    with all_or_nothing():
        atomic_write(out.csv, _csv)
        if out.parquet and parquet:
            atomic_write(out.parquet, lambda tmp: _parquet(text, tmp))


def _parquet(text: str, path: str) -> None:
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    strings = {c: pa.string() for c in ("message", "trace", "hash")}
    table = pcsv.read_csv(io.BytesIO(text.encode()),
                          convert_options=pcsv.ConvertOptions(column_types=strings))
    pq.write_table(table, path)


def read_table(path: str) -> list[dict[str, str]]:
    """The rows of an earlier run of a study (resume); [] when the file does not exist."""
    from .fileio import max_bytes, read_text

    if not os.path.exists(path):
        return []
    text = read_text(path, "-o", max_bytes("table"))
    rows = list(csv.DictReader(io.StringIO(text)))
    head = text.splitlines()[0].split(",") if text.strip() else []
    if text.strip() and ("hash" not in head or "case" not in head):
        raise InputError(path, "-o", "exists and is not a study table (no case and hash columns); "
                         "remove it or give another -o")
    return rows


# ------------------------------------------------------------------------------- execution
# what a run imports: the forkserver imports these once, and every worker forked from it has
# them; the last one also loads the base scenario's kernels there (WARM_ENV)
_WORKER_MODULES = ("distributed", "rover_sim.run", "rover_sim.cli", "rover_sim.scenario",
                   "rover_sim.testbed", "rover_sim._study_preload")
WARM_ENV = "ROVER_SIM_STUDY_WARM"   # JSON {scenario, set}, for the forkserver only


def warm(spec: Mapping[str, Any]) -> None:
    """Build the scenario ``spec`` names and take one discarded step: Numba loads (or compiles)
    the kernels of its law here, once, and every worker forked from this process has them.
    Never raises (the study's own checks report a bad scenario)."""
    from .run import warm_up
    from .scenario import build, load_scenario

    try:
        r = build(load_scenario(spec["scenario"], list(spec.get("set", []))))
        warm_up(r.sim, r.q0, r.v0)
    except Exception:  # noqa: BLE001 - a warm-up only; the workers load what they need
        pass


def _warm_spec(study_file: str) -> dict | None:
    """The base scenario of ``study_file`` (unchecked: a quick read for the warm-up)."""
    try:
        with open(study_file, "rb") as fh:
            st = tomllib.load(fh)["study"]
        scn = os.path.join(os.path.dirname(os.path.abspath(study_file)), st["scenario"])
        sets = st.get("set", [])
        if os.path.isfile(scn) and isinstance(sets, list) and all(isinstance(x, str) for x in sets):
            return {"scenario": scn, "set": sets}
    except Exception:  # noqa: BLE001 - load_study reports what is wrong with the file
        pass
    return None


def _start_method() -> str:
    """How LocalCluster starts its workers: ``forkserver`` where the platform has it (a clean,
    single-threaded server that imported rover_sim once forks each worker: no worker pays the
    imports, and no worker is forked from this multi-threaded process, the deadlock Dask's
    default ``spawn`` avoids), else ``spawn``."""
    import multiprocessing

    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


def prestart(study_file: str | None = None) -> None:
    """Start the forkserver of the local workers now: it imports :data:`_WORKER_MODULES` and,
    given ``study_file``, loads its base scenario's kernels (:func:`warm`), on the other core
    while this process reads and checks the study.  Idempotent (the server of a process starts
    once, with the first study's warm-up); a no-op where the platform has no forkserver.  The
    first LocalCluster would start it anyway, later."""
    if _start_method() != "forkserver":
        return
    import json
    import multiprocessing
    import multiprocessing.forkserver

    import distributed  # noqa: F401 - its config defaults before any dask.config.set

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(_WORKER_MODULES))
    spec = _warm_spec(study_file) if study_file else None
    if spec is not None:   # the server takes this process's environment when it starts
        os.environ[WARM_ENV] = json.dumps(spec)
    try:
        multiprocessing.forkserver.ensure_running()
    finally:
        os.environ.pop(WARM_ENV, None)


async def _warm_async(spec: Mapping[str, Any]) -> None:
    """:func:`warm` on a worker's own thread pool (Dask runs ``client.run(..., wait=False)``
    only for coroutines; its event loop keeps answering meanwhile)."""
    import asyncio

    await asyncio.to_thread(warm, spec)


def prewarm(scheduler: str, study_file: str) -> threading.Thread | None:
    """Ask the workers of the cluster at ``scheduler`` to load the base scenario's kernels
    (:func:`warm`) while this process checks the study: in a background thread that never
    raises (a scheduler that cannot be reached is reported by :func:`execute`).  Returns the
    thread (tests join it), or None without a readable base scenario."""
    spec = _warm_spec(study_file)
    if spec is None:
        return None

    def ask() -> None:
        try:
            from distributed import Client

            with Client(scheduler, timeout="10s") as c:
                c.run(_warm_async, spec, wait=False)
        except Exception:  # noqa: BLE001 - a warm-up only
            pass

    th = threading.Thread(target=ask, name="rover-sim-prewarm", daemon=True)
    th.start()
    return th


def _client(jobs: int, scheduler: str | None):
    """A Dask client: of the cluster at ``scheduler``, or of a LocalCluster of ``jobs``
    single-threaded worker processes (and that cluster, to close)."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="15s"), None
        except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, a bad address ...
            raise InputError(scheduler, "--scheduler", f"cannot connect to the Dask scheduler "
                             f"({_one_line(exc)})") from None
    prestart()
    # Dask's diagnostics cost the runs' cores: the worker's statistical profiler samples every
    # thread's stack each 10 ms (taking the GIL from the run), and this process (scheduler and
    # nannies) polled memory every 0.1 s and the system every 0.5 s; once a second still stops a
    # runaway worker (measured: this process took 13-16 % of a core during --jobs 2, 10-13 % with)
    with dask.config.set({"distributed.worker.multiprocessing-method": _start_method(),
                          "distributed.worker.profile.enabled": False,
                          "distributed.admin.system-monitor.gil.enabled": False,
                          "distributed.worker.memory.monitor-interval": "1s",
                          "distributed.admin.system-monitor.interval": "2s"}):
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=":0", silence_logs=logging.ERROR)
    return Client(cluster), cluster


def _task(study: Study, case: Case, trace: str) -> dict[str, Any]:
    return {"raw": case.raw, "file": study.scenario, "metrics": list(study.metrics),
            "user_metrics": list(study.user_metrics), "settings": dict(study.settings),
            "study_dir": os.path.dirname(os.path.abspath(study.file)), "trace": trace}


def _row(study: Study, case: Case, res: Mapping[str, Any]) -> dict[str, str]:
    row = {"case": str(case.index), "hash": case.hash}
    row.update((k, cell(v)) for k, v in case.values)
    row.update((k, cell(v)) for k, v in res.items())
    return row


@dataclass
class Outcome:
    rows: dict[int, dict[str, str]]
    ran: int
    reused: int
    dropped: int
    wall: float
    engine: str


def execute(study: Study, out: Outputs, jobs: int = 1, scheduler: str | None = None,
            keep_traces: bool = False, retry_failed: bool = False, progress: bool = False,
            on_row: Callable[[dict[str, str]], None] | None = None) -> Outcome:
    """Run the cases not already in the table (by hash), writing the table after each (and
    calling ``on_row`` with it: the benchmark's clock)."""
    old = read_table(out.csv)
    by_hash = {r.get("hash"): r for r in old}
    rows: dict[int, dict[str, str]] = {}
    todo: list[Case] = []
    for c in study.cases:
        r = by_hash.get(c.hash)
        if r is not None and not (retry_failed and r.get("status") == "failed") and \
                not (keep_traces and not (r.get("trace") and os.path.exists(r["trace"]))):
            rows[c.index] = {**{k: v for k, v in r.items() if v is not None}, "case": str(c.index),
                             **{k: cell(v) for k, v in c.values}}
        else:
            todo.append(c)
    dropped = len({r.get("hash") for r in old} - {c.hash for c in study.cases})
    reused = len(rows)
    t0 = time.perf_counter()
    engine = f"Dask scheduler {scheduler}" if scheduler else f"Dask LocalCluster, {jobs} worker process(es)"
    if rows or old:
        write_table(study, out, rows, keep_traces)
    if todo:
        _dispatch(study, out, todo, rows, jobs, scheduler, keep_traces, progress, on_row)
    return Outcome(rows, len(todo), reused, dropped, time.perf_counter() - t0, engine)


def _dispatch(study, out, todo, rows, jobs, scheduler, keep_traces, progress, on_row) -> None:
    from distributed import as_completed

    client, cluster = _client(jobs, scheduler)
    bar = None
    futs = {}
    try:
        for c in todo:
            trace = (os.path.abspath(os.path.join(out.traces, f"case_{c.index:05d}_{c.hash}.npz"))
                     if keep_traces else "")
            fut = client.submit(run_case, _task(study, c, trace), pure=False,
                                key=f"rover-sim-study-{study.name}-{c.index}-{c.hash}-{os.getpid()}")
            futs[fut] = c
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=len(todo), unit="run", desc=study.name, file=sys.stderr,
                       dynamic_ncols=True)
        bad = {"failed": 0, "diverged": 0}
        last = -math.inf
        for fut in as_completed(list(futs)):
            c = futs[fut]
            try:
                res = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker: this run's row says so
                res = {"status": "failed", "success": 0, "message": f"worker: {_one_line(exc)}"}
            rows[c.index] = _row(study, c, res)
            # the CSV at most once a second while runs finish (this process shares the cores
            # with the workers: a rewrite per short run cost them ~10 % on two cores); every row
            # is written when the study ends or is interrupted (below), the Parquet then only
            now = time.monotonic()
            if now - last >= TABLE_EVERY_S:
                write_table(study, out, rows, keep_traces, parquet=False)
                last = now
            if on_row is not None:
                on_row(rows[c.index])
            if res.get("status") in bad:
                bad[res["status"]] += 1
            if bar is not None:
                bar.set_postfix_str(f"failed {bad['failed']}, diverged {bad['diverged']}",
                                    refresh=False)
                bar.update(1)
    finally:
        write_table(study, out, rows, keep_traces)
        if bar is not None:
            bar.close()
        try:
            client.cancel(list(futs))
        except Exception:  # noqa: BLE001 - closing anyway
            pass
        client.close()
        if cluster is not None:
            cluster.close()


def summary_text(study: Study, out: Outputs, oc: Outcome) -> str:
    rows = [oc.rows[i] for i in sorted(oc.rows)]
    counts = {s: sum(r.get("status") == s for r in rows) for s in STATUSES}
    what = {"grid": "grid " + " × ".join(str(n) for n in study.shape),
            "cases": f"{len(study.cases)} cases", "monte_carlo": f"Monte Carlo, {len(study.cases)} samples"}
    walls = [float(r["wall_s"]) for r in rows if r.get("wall_s") not in (None, "")]
    rel = os.path.relpath(study.scenario)
    lines = [f"study {study.name}: {len(study.cases)} runs ({what[study.kind]}) of "
             f"{study.scenario if rel.startswith('..') else rel}",
             f"  runs          {oc.ran} run now" + (f" ({oc.engine})" if oc.ran else "")
             + f", {oc.reused} already in the table"
             + (f", {oc.dropped} rows of other configurations dropped" if oc.dropped else ""),
             "  status        " + ", ".join(f"{s} {counts[s]}" for s in STATUSES),
             f"  wall time     {oc.wall:.1f} s for this study"
             + (f"; per run mean {np.mean(walls):.2f} s, max {np.max(walls):.2f} s" if walls else ""),
             f"  table         {out.csv}" + (f" (+ {out.parquet})" if out.parquet else "")]
    for r in rows:
        if r.get("status") in ("failed", "diverged"):
            vals = ", ".join(f"{k}={r[k]}" for k in study.keys if r.get(k, "") != "")
            lines.append(f"  case {r['case']:>4} {r['status']}: ({vals}) {r.get('message', '')}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------- plots
def _num(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else float("nan")
    except ValueError:
        return float("nan")


def _default_metric(study: Study, cols: Sequence[str]) -> str:
    skip = {"case", "status", "success", "message", "wall_s", "trace", "hash", *study.keys}
    prefer = [c for c in cols if c not in skip and ":" not in c]
    return prefer[0] if prefer else "success"


def plot_study(study: Study, rows: Mapping[int, Mapping[str, str]], path: str,
               metric: str | None = None) -> str:
    """Line (one varied key), heat map (two), histogram and scatters (Monte Carlo), else the
    metric per case; returns the metric drawn."""
    from .plotting import _agg
    from .trace import atomic_write

    ordered = [rows[i] for i in sorted(rows)]
    cols = columns(study, ordered, False)
    metric = metric or study.plot_metric or _default_metric(study, cols)
    if metric not in cols:
        raise InputError(study.file, "plot_metric", f"no column {metric!r} in the table (columns: "
                         f"{', '.join(c for c in cols if c not in ('hash', 'message', 'trace'))})")
    plt = _agg()
    # a case that leaves a key out runs the base scenario's value: labelled "base"
    vals = {c.index: {k: dict(c.values).get(k, "base") for k in study.keys} for c in study.cases}
    y = {i: _num(rows[i].get(metric)) for i in rows}
    status = {i: rows[i].get("status", "") for i in rows}
    title = f"study {study.name}: {metric}"
    if study.kind == "monte_carlo":
        fig = _plot_mc(plt, study, vals, y, metric)
    elif len(study.keys) == 1:
        fig = _plot_line(plt, study.keys[0], vals, y, status, metric)
    elif len(study.keys) == 2:
        fig = _plot_heat(plt, study.keys, vals, y, status, metric)
    else:
        fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
        idx = sorted(y)
        ax.bar(idx, [y[i] for i in idx])
        ax.set_xlabel("case")
        ax.set_ylabel(metric)
    fig.suptitle(title)
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return metric


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _plot_line(plt, key_, vals, y, status, metric):
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    idx = sorted(y)
    xs = [vals[i][key_] for i in idx]
    numeric = all(_is_num(x) for x in xs)
    xpos = [float(x) for x in xs] if numeric else list(range(len(xs)))
    ax.plot(xpos, [y[i] for i in idx], "o-")
    for xp, i in zip(xpos, idx):
        if status[i] != "ok":
            ax.annotate(status[i], (xp, y[i] if y[i] == y[i] else 0.0), fontsize=8, color="C3")
    if not numeric:
        ax.set_xticks(xpos, [str(x) for x in xs])
    ax.set_xlabel(key_)
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    return fig


def _plot_heat(plt, keys, vals, y, status, metric):
    ka, kb = keys
    ua = list(dict.fromkeys(vals[i][ka] for i in sorted(vals)))
    ub = list(dict.fromkeys(vals[i][kb] for i in sorted(vals)))
    Z = np.full((len(ua), len(ub)), np.nan)
    tag = np.full(Z.shape, "", dtype=object)
    for i, v in y.items():
        Z[ua.index(vals[i][ka]), ub.index(vals[i][kb])] = v
        tag[ua.index(vals[i][ka]), ub.index(vals[i][kb])] = "" if status[i] == "ok" else status[i]
    fig, ax = plt.subplots(figsize=(1.6 * len(ub) + 3, 0.8 * len(ua) + 2.5), constrained_layout=True)
    im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis")
    for a in range(len(ua)):
        for b in range(len(ub)):
            text = "—" if Z[a, b] != Z[a, b] else f"{Z[a, b]:.3g}"
            ax.text(b, a, text + (f"\n{tag[a, b]}" if tag[a, b] else ""), ha="center",
                    va="center", fontsize=8, color="k" if Z[a, b] != Z[a, b] else "w")
    ax.set_xticks(range(len(ub)), [str(v) for v in ub])
    ax.set_yticks(range(len(ua)), [str(v) for v in ua])
    ax.set_xlabel(kb)
    ax.set_ylabel(ka)
    fig.colorbar(im, ax=ax, label=metric)
    return fig


def _plot_mc(plt, study, vals, y, metric):
    keys = study.keys
    ncol = min(4, 1 + len(keys))
    nrow = -(-(1 + len(keys)) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4 * ncol, 3.6 * nrow), constrained_layout=True,
                             squeeze=False)
    axes = axes.ravel()
    for a in axes[1 + len(keys):]:
        a.set_visible(False)
    ys = np.array([y[i] for i in sorted(y)])
    ok = ys[np.isfinite(ys)]
    axes[0].hist(ok, bins=max(5, int(np.sqrt(max(ok.size, 1)))))
    axes[0].set_xlabel(metric)
    axes[0].set_ylabel("runs")
    if ok.size:
        axes[0].set_title(f"{ok.size} runs: mean {ok.mean():.3g}, std "
                          f"{ok.std(ddof=1) if ok.size > 1 else 0:.3g}", fontsize=9)
    for a, k in zip(axes[1:], keys):
        a.scatter([vals[i][k] for i in sorted(y)], ys, s=12)
        a.set_xlabel(k)
        a.set_ylabel(metric)
    return fig


# -------------------------------------------------------------------------------- command
def command(args, tty: bool) -> int:
    """``rover-sim study``: check, run what is missing, write the table, plot, summarise."""
    from .cli import CliError, _check_outputs

    if args.scheduler and args.jobs is not None:
        raise CliError("--scheduler: give either --jobs (local processes) or --scheduler, not both")
    if args.scheduler:
        prewarm(args.scheduler, args.study)   # the cluster's workers load the kernels meanwhile
    else:
        prestart(args.study)   # the workers' imports and kernels, on the other core, meanwhile
    study = load_study(args.study)
    out = outputs(study, args.output)
    _check_outputs((out.csv, "-o"), (out.parquet, "-o (Parquet beside the CSV)"),
                   (args.plot, "--plot"),
                   (os.path.join(out.traces, "case.npz") if args.keep_traces else None, "--keep-traces"),
                   inputs=[args.study, study.scenario])
    jobs = args.jobs if args.jobs is not None else 1
    jobs = (os.cpu_count() or 1) if jobs == 0 else jobs
    oc = execute(study, out, jobs, args.scheduler, args.keep_traces, args.retry_failed, tty)
    if args.plot:
        m = plot_study(study, oc.rows, args.plot, args.plot_metric)
        print(f"rover-sim: plot of {m} -> {args.plot}", file=sys.stderr)
    print(summary_text(study, out, oc))
    return 0
