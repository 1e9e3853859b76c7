"""``rover-sim``: the command line of DESIGN §6.

    rover-sim run SCENARIO.toml [-o TRACE.npz] [--law NAME] [--set KEY=VALUE ...]
    rover-sim sweep SCENARIO.toml --slips 0.1,0.2,... [-o OUT.csv] [--plot OUT.png] [--jobs N]
    rover-sim wheel --law NAME --soil PRESET_OR_FILE --radius R --width B --load W --slip S[,S...]
                    [--slip-angle DEG[,DEG...]] [--grouser-height M --grouser-count N]
    rover-sim wheel --soil PRESET_OR_FILE --conditions FILE.csv      (one prediction per row)
    rover-sim fit DATA.csv --soil START --fit k_phi,phi,K,... -o FITTED.toml [--plot FIT.png]
                  [--test TEST.csv | --holdout FRACTION --seed N]
    rover-sim plot TRACE.npz -o OUT.png
    rover-sim play TRACE.npz [--html OUT.html]
    rover-sim check SCENARIO.toml      rover-sim laws      rover-sim soils      rover-sim schema
    rover-sim compare A.npz B.npz [--tol CHANNEL=VALUE ...]   (exit 1 when outside tolerance)
    rover-sim study STUDY.toml [-o OUT.csv] [--jobs N | --scheduler tcp://HOST:PORT] [--plot OUT.png]

Exit codes: 0 done; 1 ``compare`` found differences, or an internal error (a bug: one line
``rover-sim: internal error: ...``, never a traceback); 2 bad input (scenario, soil, law, model,
terrain, trace, an output that cannot be written) or a diverged run, with one line
``rover-sim: <file>: <field>: <problem>`` on stderr and no output file; 130 on Ctrl-C (SIGINT)
and 143 on SIGTERM (128 + the signal number, as a shell reports a process killed by it), with one
line and no partial file (every output goes through :func:`rover_sim.fileio.atomic_write`, and
every output is checked before the simulation starts).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import Any, Sequence

import numpy as np

from . import __version__


class CliError(ValueError):
    """Bad command-line input (one line)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it unwinds like Ctrl-C (temporary files
    removed, a sweep's workers stopped)."""


def _bad_input() -> tuple[type[BaseException], ...]:
    from contact_laws.base import ParameterError
    from contact_laws.soil import SoilFileError

    from .simulator import SimulationDiverged
    from .model import ModelError
    from .scenario import ScenarioError
    from .terrain import TerrainError
    from .trace import TraceError
    from .conditions import ConditionsError
    from .fileio import InputError, OutputError
    from .fit import FitError

    return (CliError, ScenarioError, ModelError, TerrainError, SoilFileError, ParameterError,
            TraceError, SimulationDiverged, InputError, OutputError, ConditionsError, FitError)


def _check_outputs(*pairs: tuple[str | None, str], inputs: Sequence[str] = ()) -> None:
    """Every output checked before any work (:func:`rover_sim.fileio.check_output`), none the
    same file as another output or an input."""
    from .fileio import OutputError, check_output

    seen: dict[str, str] = {}
    for path, option in pairs:
        if not path:
            continue
        check_output(path, option)
        real = os.path.realpath(path)
        if real in seen:
            raise OutputError(path, option, f"the same file as {seen[real]}")
        for src in inputs:
            if os.path.exists(path) and os.path.exists(src) and os.path.samefile(path, src):
                raise OutputError(path, option, "is the input file; writing it would destroy it")
        seen[real] = option


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (0: one per CPU), got {n}")
    return n


def _number(text: str, ok, need: str) -> float:
    """An option's number, or argparse's one-line error saying what it ``need``s."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(x) and ok(x)):
        raise argparse.ArgumentTypeError(f"must be {need}, got {text}")
    return x


def _finite_nonneg(text: str) -> float:
    return _number(text, lambda x: x >= 0.0, "a finite number >= 0")


def _warn_implausible(scn, model) -> list[str]:
    """Print the scenario's start-time warning now (before a long run), and return it."""
    from .scenario import implausible

    text = implausible(scn, model)
    if text:
        _warn(f"{scn.file}: {text}")
    return [f"{scn.file}: {text}"] if text else []


def _floats(text: str, option: str) -> list[float]:
    """A comma-separated list of slips, each in [-1, 1]."""
    out = []
    for piece in text.split(","):
        piece = piece.strip()
        try:
            s = float(piece)
        except ValueError:
            raise CliError(f"{option}: not a number: {piece!r}") from None
        if not (-1.0 <= s <= 1.0):
            raise CliError(f"{option}: slip {s:g} outside [-1, 1]")
        out.append(s)
    if not out:
        raise CliError(f"{option}: no slip given")
    return out


def _positive(text: str) -> float:
    return _number(text, lambda x: x > 0.0, "> 0")


def _stderr_tty() -> bool:
    return hasattr(sys.stderr, "isatty") and sys.stderr.isatty()


# ------------------------------------------------------------------------------------- run
def _progress(n_steps: int):
    """A tqdm bar on a terminal, nothing otherwise; returns (callback, close)."""
    if not _stderr_tty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=n_steps, unit="step", file=sys.stderr, dynamic_ncols=True, leave=False)
    chunk = max(1, n_steps // 200)

    def cb(k: int) -> None:
        if (k + 1) % chunk == 0:
            bar.update(chunk)

    return cb, bar.close


def _terrain_sample(scn, sim, q0, channels) -> dict[str, np.ndarray]:
    """The terrain over the driven area plus margin (playback never rebuilds the terrain)."""
    model = sim.model
    base = channels["base_position"]
    reach = 0.0
    for w, p in zip(model.wheels, model.wheel_centres(q0)[0]):  # how far the wheels reach from the base
        reach = max(reach, float(np.linalg.norm((p - base[0])[:2])) + w.radius)
    pad = reach + scn.record.terrain_margin
    lo, hi = base[:, :2].min(axis=0) - pad, base[:, :2].max(axis=0) + pad
    axes = []
    for a, b in zip(lo, hi):
        n = int(min(256, max(2, math.ceil((b - a) / scn.record.terrain_spacing) + 1)))
        axes.append(np.linspace(a, b, n))
    X, Y = np.meshgrid(axes[0], axes[1], indexing="ij")
    return {"terrain_x": axes[0], "terrain_y": axes[1], "terrain_z": sim.terrain.height(X, Y)}


def _terrain_line(td) -> str:
    """The deformable terrain at the end of a run: cells, deepest rut, highest berm, balance."""
    ij, vals = td.cells()
    dh = vals[:, 0] if len(vals) else np.zeros(1)
    bal, scale = td.volume_balance()
    return (f"  terrain       {len(ij)} cells touched ({td.nbytes / 1e6:.1f} MB), ruts to "
            f"{-1e3 * min(dh.min(), 0.0):.1f} mm, berms to {1e3 * max(dh.max(), 0.0):.1f} mm; "
            f"soil volume kept to {abs(bal) / max(scale, 1e-300):.1e}")


def _compiling_note() -> None:
    print("rover-sim: compiling the Numba kernels of this law's step (the first run after "
          "installing or editing them: a minute or more; cached for later runs) ...",
          file=sys.stderr, flush=True)


def _summary(scn, r, st, wall: float, out: str | None, warm: float = 0.0, data=None) -> str:
    """The one-screen summary of a run from its :class:`~rover_sim.run.RunStats`: motion, slip,
    energy, a line per wheel, speed."""
    sim = r.sim
    path = st.path
    net = st.p_last - st.p_first
    sim_time = scn.n_steps * sim.h
    soil = scn.soil.soil.name if scn.soil.soil else "none"
    terrain = scn.terrain.kind + (f", deformable ({scn.terrain.cell * 1e3:g} mm cells)"
                                  if scn.terrain.deformable else "")
    lines = [f"{scn.name}: law {scn.law.name}, soil {soil}, terrain {terrain}, "
             f"g {sim.gravity:g} m/s², {sim_time:g} s at dt {sim.h * 1e3:g} ms",
             f"  distance      {path:.3f} m along the path (net Δx {net[0]:+.3f} m, "
             f"Δy {net[1]:+.3f} m, Δz {net[2]:+.3f} m)",
             f"  mean speed    {path / max(sim_time, 1e-12):.4f} m/s",
             f"  mean slip     {st.mean_slip:+.3f} (wheels in contact, after the first 10 %)",
             f"  energy used   {st.energy_J + st.row_work_J:.2f} J (actuators {st.energy_J:.2f} J, "
             f"prescribed motions {st.row_work_J:.2f} J)"]
    lines += _wheel_lines(st)
    if r.rig is not None:
        lines.append(_rig_line(st, r.rig))
    if data is not None and data.terrain is not None:
        lines.append(_terrain_line(data.terrain))
    rtf = sim_time / wall if wall > 0 else float("inf")
    lines.append(f"  wall time     {wall:.2f} s, real-time factor {rtf:.2f}")
    if warm > 1.0:
        lines.append(f"  first step    {warm:.1f} s before the run: compiling the kernels "
                     f"(once; Numba caches them for later runs)")
    if out:
        lines.append(f"  trace         {out}")
    return "\n".join(lines)


def _wheel_lines(st) -> list[str]:
    out = [f"  {'wheel':<24}{'max sinkage':>14}{'mean slip':>11}{'mean F_t':>10}{'mean F_n':>10}"
           f"{'mean torque':>13}"]
    slip, Ft, Fn, tq = (st.late_mean(k) for k in ("slip", "F_t", "F_n", "torque"))
    for i, name in enumerate(st.wheel_names):
        out.append(f"  {name:<24}{st.max_sinkage[i] * 1e3:>11.2f} mm{slip[i]:>+11.3f}"
                   f"{Ft[i]:>8.1f} N{Fn[i]:>8.1f} N{tq[i]:>9.2f} N·m")
    return out


def _rig_line(st, rig) -> str:
    """Drawbar pull and torque as the rig measures them (constraint multipliers, DESIGN §4)."""
    dp = -st.rig_mean(f"velocity:{rig['carriage_joint']}")
    tq = st.rig_mean(f"velocity:{rig['wheel_joint']}")
    return (f"  test bed      slip {rig['slip']:g}, load {rig['load_N']:.1f} N: drawbar pull "
            f"{dp:.2f} N, torque {tq:.3f} N·m (mean of the last 25 %)")


def _check_forces(scn, sim, st) -> None:
    """Forces far beyond the rover's weight: a blow-up the velocity check did not catch."""
    from .simulator import SimulationDiverged
    from .testbed import excess_message, force_limit

    if st.excess is not None:
        what, t, value = st.excess
        exc = SimulationDiverged(int(round(t / sim.h)), t,
                                 excess_message(what, value, force_limit(sim)))
        raise _diverged(scn, exc)


def _diverged(scn, exc) -> Exception:
    from .scenario import ScenarioError
    from .simulator import ContradictoryConstraints

    if isinstance(exc, ContradictoryConstraints):
        return ScenarioError(scn.file, "contact.law", f"{exc}; a smaller step will not help")
    return ScenarioError(scn.file, "sim", f"{exc}; try a smaller sim.dt or other contact.params")


def _warn(line: str) -> None:
    print(f"rover-sim: warning: {line}", file=sys.stderr)


def _wheel_text(w) -> str:
    """A wheel's size, side, spin sign and where its size came from (run and check)."""
    return (f"r {w.radius:.4f} m  b {w.width:.4f} m  {w.side or '-':<6} "
            f"{'+' if w.sign > 0 else '-'}spin forward  ({w.source})")


def _rover_lines(r) -> list[str]:
    """The rover as the run sees it: wheels (name, r, b, side) and forward (the other joints:
    :func:`rover_sim.body_contact.joint_lines`)."""
    m = r.sim.model
    lines = [f"rover {os.path.basename(m.urdf)}: {m.total_mass:.2f} kg, {m.nw} wheels, forward "
             f"{_vec_text(m.forward)} ({m.forward_how})"]
    lines += [f"  wheel {w.name:<22} {_wheel_text(w)}" for w in m.wheels]
    return lines


def _vec_text(v) -> str:
    for name, u in (("+x", (1, 0, 0)), ("-x", (-1, 0, 0)), ("+y", (0, 1, 0)), ("-y", (0, -1, 0))):
        if np.allclose(v, u):
            return name
    return "(" + ", ".join(f"{x:.3g}" for x in v) + ")"


def _check_trace_size(scn, r) -> None:
    """Refuse, before the run, a trace that would not fit ``record.max_bytes`` in memory."""
    from .run import record_bytes, trace_bytes
    from .scenario import ScenarioError

    size, limit = trace_bytes(r), scn.record.max_bytes
    if size <= limit:
        return
    m = int(limit // record_bytes(r.sim))  # records that fit; n_steps // e + 1 <= m  <=>  e > n_steps / m
    hint = (f"record.every = {r.n_steps // m + 1} (record.dt = {(r.n_steps // m + 1) * r.h:g} s) "
            "fits" if m >= 2 else "no record.every fits")
    raise ScenarioError(scn.file, "record", f"the trace would hold {size / 1e9:.3g} GB in memory "
                        f"({r.n_steps // r.record_every + 1} samples every {r.record_every} steps), "
                        f"above record.max_bytes = {limit:.3g} bytes; {hint}, or raise "
                        "record.max_bytes, or run with --no-trace")


def cmd_run(args) -> int:
    from .plausibility import Plausibility
    from .run import Progress, RunStats, TraceRecorder, run, warm_up
    from .testbed import force_limit
    from .scenario import build, load_scenario
    from .simulator import SimulationDiverged
    from .trace import run_meta, write_trace

    sets = list(args.set or ())
    if args.terrain_from:    # a path from here, not from the scenario's directory as --set's are
        sets.append(f"terrain.from_trace={os.path.abspath(args.terrain_from)}")
    scn = load_scenario(args.scenario, sets, args.law)
    r = build(scn)
    sim, q0 = r.sim, r.q0
    out = None if args.no_trace else (args.output or f"{scn.name}.npz")
    _check_outputs((out, "-o"), inputs=[args.scenario] + ([args.terrain_from] if args.terrain_from else []))
    if out:
        _check_trace_size(scn, r)
    given = _warn_implausible(scn, sim.model)
    print("\n".join(_rover_lines(r)))
    from .body_contact import joint_lines
    for line in joint_lines(sim):        # how each movable non-wheel joint is treated
        print(line, flush=True)
    # told on a terminal only, as the progress bar (stderr stays empty for scripts)
    warm = warm_up(sim, q0, r.v0, _compiling_note if sys.stderr.isatty() else None)
    cb, close = _progress(scn.n_steps + 1)
    stats = RunStats(force_limit(sim))
    rec = TraceRecorder() if out else None  # --no-trace holds no trace: the summary streams
    plaus = Plausibility(given=given)  # its lines are printed once the run has ended well: an error stays one line
    t0 = time.perf_counter()
    try:
        data = run(r, [stats, plaus] + ([rec] if rec else []) +
                   ([Progress(cb)] if cb is not None else []))
    except SimulationDiverged as exc:
        raise _diverged(scn, exc) from None
    finally:
        close()
    wall = time.perf_counter() - t0
    _check_forces(scn, sim, stats)
    if rec is not None:  # these two read the recorded samples (none with --no-trace)
        from .body_contact import body_warnings, limit_warnings
        trace = rec.result()
        for w in limit_warnings(sim, trace):
            plaus.note("joint_limit", w)
        for w in body_warnings(trace, sim):
            plaus.note("body_contact", w)
    for w in plaus.warnings:
        if w["kind"] != "scenario":  # printed before the run
            _warn(w["message"])
    if out:
        trace = rec.result()
        channels = dict(trace.channels)
        channels["wheel_names"] = np.array(trace.wheel_names)
        if trace.body_names:
            channels["body_names"] = np.array(trace.body_names)
        channels.update(_terrain_sample(scn, sim, q0, channels))
        write_trace(out, channels, run_meta(scn, r, trace, plaus.warnings))
    print(_summary(scn, r, stats, wall, out, warm, data))
    n = plaus.count()
    print(f"  warnings      {n}" + (" (on stderr; in the trace's meta[\"warnings\"])" if n else ""))
    return 0


# ----------------------------------------------------------------------------------- sweep
def _print_rows(rows, how: str, output: str | None, extra) -> None:
    from .testbed import rows_to_csv
    from .trace import atomic_write

    text = rows_to_csv(rows, extra)

    def _write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    if output:
        atomic_write(output, _write, suffix=".csv")
        print(f"rover-sim: {len(rows)} rows ({how}) -> {output}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    for r in rows:
        if not r.steady:
            print(f"rover-sim: warning: slip {r.slip:g}: steady state not reached "
                  f"(after {r.time_s:g} s); the row is the last window's mean", file=sys.stderr)


def _row_note(row) -> None:
    if _stderr_tty():
        print(f"  slip {row.slip:g}: {'steady' if row.steady else 'NOT steady'} after "
              f"{row.time_s:.2f} s", file=sys.stderr)


def cmd_sweep(args) -> int:
    from .simulator import SimulationDiverged
    from .scenario import load_scenario
    from .testbed import EXTRA_COLUMNS, plot_sweep, sweep

    from .fileio import all_or_nothing

    scn = load_scenario(args.scenario, args.set or (), args.law)
    slips = _floats(args.slips, "--slips")
    _check_outputs((args.output, "-o"), (args.plot, "--plot"), inputs=[args.scenario])
    from .scenario import build_model

    _warn_implausible(scn, build_model(scn))
    jobs = (os.cpu_count() or 1) if args.jobs == 0 else args.jobs
    try:
        rows = sweep(scn, slips, jobs, on_row=_row_note)
    except SimulationDiverged as exc:
        raise _diverged(scn, exc) from None
    with all_or_nothing():  # the CSV and the PNG appear together or not at all
        if args.plot:
            plot_sweep(rows, args.plot, f"{scn.name}: {scn.law.name}")
        _print_rows(rows, "dynamic test bed", args.output, EXTRA_COLUMNS)
    return 0


# ----------------------------------------------------------------------------------- wheel
def _soil_table(text: str) -> dict[str, Any]:
    from contact_laws.soil import PRESETS, load_soil_file

    if text in PRESETS:
        return {"preset": text}
    if text.endswith(".toml") or os.path.sep in text or os.path.exists(text):
        from .fileio import InputError, max_bytes, read_text

        try:
            read_text(text, "soil file", max_bytes("soil"))
        except InputError as exc:
            raise CliError(f"--soil: {exc}") from None
        load_soil_file(text)  # its own errors name the file and the key
        return {"file": os.path.abspath(text)}
    raise CliError(f"--soil: unknown soil preset {text!r} (presets: {', '.join(sorted(PRESETS))}; "
                   "or a soil .toml file)")


def cmd_wheel(args) -> int:
    from contact_laws.base import get_law

    from .simulator import SimulationDiverged
    from .scenario import ScenarioError, apply_override
    from .testbed import wheel_scenario, wheel_table

    if args.conditions or args.slip_angle or args.grouser_height or args.grouser_count:
        return _wheel_solver(args)
    for opt in ("radius", "width", "load", "slip"):
        if getattr(args, opt) is None:
            raise CliError(f"--{opt}: required (or give --conditions FILE.csv)")
    slips = _floats(args.slip, "--slip")
    _check_outputs((args.output, "-o"))
    try:
        get_law(args.law)
    except Exception as exc:
        raise CliError(f"--law: {str(exc).split(': ', 1)[-1]}") from None
    params: dict[str, Any] = {}
    for p in args.param or ():
        apply_override(params, p, "rover-sim wheel")
    try:
        scn = wheel_scenario(args.law, _soil_table(args.soil), args.radius, args.width, args.load,
                             params, args.gravity, args.dt, args.max_time)
    except ScenarioError as exc:  # name the option, not the synthetic scenario
        raise CliError(f"{_option_of(exc.field)}: {exc.problem}") from None
    from .scenario import implausible

    text = implausible(scn, None).replace("sim.gravity", "--gravity")
    if text:
        print(f"rover-sim: warning: wheel: {text}", file=sys.stderr)
    try:
        rows, how = wheel_table(scn, slips, args.jobs)
    except SimulationDiverged as exc:
        raise CliError(f"--law {args.law}: the dynamic test bed diverged: {exc}") from None
    extra = ("steady",) if how.startswith("steady") else ("steady", "time_s", "carriage_speed_m_s",
                                                         "wheel_speed_rad_s")
    _print_rows(rows, how, args.output, extra)
    return 0


def _solver_law(args, option: str):
    """The bekker law of ``--soil`` and ``--param`` (the solver path of wheel and fit)."""
    from contact_laws.base import ParameterError, make_law
    from contact_laws.soil import resolve_soil

    from .scenario import apply_override

    if args.law != "bekker":
        raise CliError(f"{option}: needs the steady-state solver of the bekker law, not --law {args.law}")
    params: dict[str, Any] = {}
    for p in args.param or ():
        apply_override(params, p, "rover-sim")
    soil = resolve_soil(**_soil_table(args.soil), origin=args.soil)
    try:
        return make_law("bekker", params, soil)
    except ParameterError as exc:
        raise CliError(f"--param {exc.field}: {str(exc)[len(exc.field) + 2:]}") from None


def _wheel_solver(args) -> int:
    """``wheel`` with slip angles, grousers or a conditions file: the bekker solver per row."""
    from .conditions import (Conditions, predict, predictions_csv, read_conditions,
                             solver_accepts, steady_state_options)

    _check_outputs((args.output, "-o"), inputs=[args.conditions] if args.conditions else [])
    law = _solver_law(args, "--conditions" if args.conditions else "--slip-angle")
    if args.conditions:
        cond = read_conditions(args.conditions)
    else:
        for opt in ("radius", "width", "load", "slip"):
            if getattr(args, opt) is None:
                raise CliError(f"--{opt}: required (or give --conditions FILE.csv)")
        slips = _floats(args.slip, "--slip")
        angles = _degrees(args.slip_angle or "0")
        if (args.grouser_height or args.grouser_count) and not solver_accepts("grouser_height"):
            raise CliError("--grouser-height: this version of the bekker law has no grouser model")
        n = len(slips) * len(angles)
        ones = np.ones(n)
        cond = Conditions("rover-sim wheel", tuple(f"beta{a:g}_s{s:g}" for a in angles for s in slips),
                          args.radius * ones, args.width * ones, args.load * ones,
                          np.array([s for _ in angles for s in slips]),
                          np.radians([a for a in angles for _ in slips]),
                          (args.grouser_height or 0.0) * ones, float(args.grouser_count or 0) * ones)
    _warn_grousers(cond)
    pred = predict(cond, law.soil, steady_state_options(law), args.gravity)
    text = predictions_csv(cond, pred)
    if args.output:
        _write_text(args.output, text, ".csv")
        print(f"rover-sim: {len(cond)} rows (steady-state solver of law 'bekker') -> {args.output}",
              file=sys.stderr)
    else:
        sys.stdout.write(text)
    for i in np.flatnonzero(~pred["converged"]):
        print(f"rover-sim: warning: {cond.ids[i]}: the soil does not carry the load within z <= r "
              "(NaN row)", file=sys.stderr)
    return 0


def _warn_grousers(cond) -> None:
    from .conditions import smooth_by_default

    n = smooth_by_default(cond)
    if n:
        print(f"rover-sim: warning: {cond.file}: {n} rows give grouser_height_m without "
              "grouser_count: predicted as smooth wheels", file=sys.stderr)


def _write_text(path: str, text: str, suffix: str) -> None:
    from .trace import atomic_write

    def _write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    atomic_write(path, _write, suffix=suffix)


def _degrees(text: str) -> list[float]:
    out = []
    for piece in text.split(","):
        try:
            a = float(piece)
        except ValueError:
            raise CliError(f"--slip-angle: not a number: {piece.strip()!r}") from None
        if not (abs(a) < 90.0):
            raise CliError(f"--slip-angle: {a:g} deg outside (-90, 90)")
        out.append(a)
    return out


def cmd_fit(args) -> int:
    """``fit``: the logic is :mod:`rover_sim.fit`; here the options and the files."""
    from . import fit as F
    from .conditions import read_conditions, steady_state_options

    _check_outputs((args.output, "-o"), (args.plot, "--plot"),
                   inputs=[p for p in (args.data, args.test) if p])
    law = _solver_law(args, "--law")
    cond = read_conditions(args.data)
    specs = F.parse_params(args.fit, law.soil, args.bound or ())
    scales = {}
    for item in args.scale or ():
        q, sep, v = item.partition("=")
        try:
            scales[q.strip()] = float(v)
        except ValueError:
            raise CliError(f"--scale: expected QUANTITY=VALUE, got {item!r}") from None
    if args.test and args.holdout is not None:
        raise CliError("--test: give either --test or --holdout, not both")
    _warn_grousers(cond)
    train, test = cond, None
    if args.test:
        test = read_conditions(args.test)
    elif args.holdout is not None:
        train, test = F.holdout_split(cond, args.holdout, args.seed)
    res = F.fit(train, law.soil, specs, steady_state_options(law), args.weights, scales, args.gravity,
                starts=args.starts, seed=args.seed)
    held = F.heldout_errors(res, train, test, args.gravity) if test is not None else None
    command = "rover-sim fit " + " ".join(sys.argv[2:] if sys.argv[1:2] == ["fit"] else sys.argv[1:])
    text = F.fitted_toml(res, train, command, held)
    from .fileio import all_or_nothing
    with all_or_nothing():  # the soil file and its plot appear together or not at all
        if args.plot:
            F.plot_fit(args.plot, res, train, test, held["_pred"] if held else None,
                       f"rover-sim fit: {os.path.basename(args.data)}")
        _write_text(args.output, text, ".toml")
    print(F.summary_text(res, train, held, per_point=args.verbose))
    print(f"rover-sim: fitted soil -> {args.output}" + (f", plot -> {args.plot}" if args.plot else ""),
          file=sys.stderr)
    for name, side in res.at_bound.items():
        print(f"rover-sim: warning: {name} ended at its {side} bound", file=sys.stderr)
    for w in res.warnings:
        print(f"rover-sim: warning: {w}", file=sys.stderr)
    return 0


def _option_of(field: str) -> str:
    if field.startswith("contact.params."):
        return f"--param {field[len('contact.params.'):]}"
    return {"contact.law": "--law", "model.wheel_radius": "--radius",
            "model.wheel_width": "--width", "testbed.load_N": "--load", "sim.gravity": "--gravity",
            "sim.dt": "--dt", "sim.duration": "--max-time", "testbed.max_time": "--max-time"}.get(
        field, "--soil" if field.startswith("soil") else field)


# ------------------------------------------------------------------------------ the others
def cmd_check(args) -> int:
    from .scenario import build, load_scenario
    from .trace import law_params

    scn = load_scenario(args.scenario, args.set or (), args.law)
    r = build(scn)
    sim = r.sim
    _warn_implausible(scn, sim.model)
    sim.step(sim.create_data(), r.q0, r.v0, 0.0, None)  # the law and the step run on this model
    m = sim.model
    soil = scn.soil.soil
    print(f"{scn.file}: ok")
    print(f"  name       {scn.name}" + (f" — {scn.description}" if scn.description else ""))
    print(f"  model      {m.urdf} ({'floating' if m.floating else 'fixed'} base, nq {m.nq}, "
          f"nv {m.nv}, mass {m.total_mass:.2f} kg, forward "
          f"{_vec_text(m.forward)}: {m.forward_how})")
    for line in m.warnings:
        _warn(line)
    for w in m.wheels:
        print(f"    wheel    {w.name:<22} joint {w.joint:<26} {_wheel_text(w)}")
    from .body_contact import joint_lines
    for line in joint_lines(r.sim):
        print("  " + line)
    print(f"  terrain    {scn.terrain.kind}")
    print(f"  soil       {soil.name if soil else 'none'}")
    print(f"  law        {scn.law.name} {law_params(scn.law)}")
    print(f"  sim        dt {scn.sim.dt:g} s, duration {scn.sim.duration:g} s "
          f"({scn.n_steps} steps), gravity {scn.sim.gravity:g} m/s², record every "
          f"{scn.record_every} steps")
    for c in r.commands:
        print(f"  command    {c.kind:<8} {', '.join(c.joints)}  (value at t=0: {c.value(0.0):g})")
    if r.rig:
        rig = r.rig
        print(f"  test bed   carriage {rig['v']:g} m/s, wheel {rig['omega']:.4g} rad/s (slip {rig['slip']:g}), "
              f"load {rig['load_N']:.2f} N (extra vertical force {rig['extra_force_N']:+.2f} N)")
    return 0


def cmd_plot(args) -> int:
    from .plotting import plot_trace
    from .trace import read_trace

    _check_outputs((args.output, "-o"), inputs=[args.trace])
    plot_trace(read_trace(args.trace), args.output)
    print(f"rover-sim: plot -> {args.output}", file=sys.stderr)
    return 0


def cmd_play(args) -> int:
    from .trace import read_trace

    _check_outputs((args.html, "--html"), inputs=[args.trace])
    read_trace(args.trace)  # a bad trace fails here with one line, before any server starts
    try:
        from . import playback
    except ImportError as exc:
        raise CliError(f"play: meshcat playback is not available ({exc})") from None
    if args.html:
        info = playback.export_html(args.trace, args.html)
        print(f"rover-sim: {info.path}: {info.size_bytes / 1e6:.1f} MB, {info.n_frames} frames at "
              f"{info.fps:.3g} fps ({info.duration:.3g} s)", file=sys.stderr)
        return 0
    playback.play_live(args.trace, open_browser=args.open,
                       hold=True if args.seconds is None else args.seconds)
    return 0


def cmd_compare(args) -> int:
    from .testing import compare_command

    try:
        return compare_command(args.obtained, args.expected, args.tol or ())
    except _bad_input():
        raise
    except Exception as exc:  # noqa: BLE001 - exit 1 means "differences found": never a crash
        text = " ".join(str(exc).split())[:200]
        raise CliError(f"compare: {args.obtained} and {args.expected} cannot be compared "
                       f"({type(exc).__name__}: {text})") from None


def cmd_study(args) -> int:
    """``study``: the logic is :mod:`rover_sim.study`."""
    from .study import command

    return command(args, _stderr_tty())


def cmd_laws(args) -> int:
    from contact_laws.base import available_laws, get_law

    for name in available_laws():
        cls = get_law(name)
        doc = (cls.__doc__ or "").strip().splitlines()
        first = doc[0] if doc and not doc[0].startswith(cls.__name__ + "(") else ""
        print(f"{name}" + (f": {first}" if first else "") + ("  [uses soil]" if cls.uses_soil else ""))
        for p in cls.parameters():
            unit = f" [{p['unit']}]" if p["unit"] and p["unit"] != "-" else ""
            print(f"    {p['name']:<18} = {p['default']!r:<10}{unit:<12} {p['doc']}")
    return 0


def cmd_soils(args) -> int:
    import math as _m

    from contact_laws.soil import PRESETS, soil_to_toml

    if args.toml:
        if args.toml not in PRESETS:
            raise CliError(f"--toml: unknown soil preset {args.toml!r} (presets: "
                           f"{', '.join(sorted(PRESETS))})")
        sys.stdout.write(soil_to_toml(PRESETS[args.toml]))
        return 0
    for name in sorted(PRESETS):
        s = PRESETS[name]
        print(f"{name}")
        print(f"    n {s.n:g}   k_c {s.k_c:.6g} N/m^(n+1)   k_phi {s.k_phi:.6g} N/m^(n+2)   "
              f"c {s.cohesion:.6g} Pa   phi {_m.degrees(s.friction_angle):.4g} deg")
        print(f"    K {s.K:g} m   K_y {s.K_y:g} m   c1 {s.c1:g}   c2 {s.c2:g}   n1 {s.n1:g}   "
              f"density {s.density:g} kg/m³")
        print(f"    source: {s.source}")
        if s.notes:
            print(f"    notes:  {s.notes}")
    return 0


def cmd_schema(args) -> int:
    from .scenario import schema_text

    print(schema_text())
    return 0


# ---------------------------------------------------------------------------------- parser
def _scenario_opts(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--law", metavar="NAME", help="swap the contact law (its default parameters, "
                   "the scenario's soil); see `rover-sim laws`")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario key, e.g. sim.duration=0.2 or commands[0].value=1.5 "
                        "(repeatable; VALUE is a TOML literal or else a string)")


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line on stderr and exit 2, like every other bad input."""

    def error(self, message: str):
        cmd = self.prog[len("rover-sim"):].strip()
        self.exit(2, f"rover-sim: {cmd + ': ' if cmd else ''}{' '.join(message.split())} "
                     f"(see {self.prog} --help)\n")


def make_parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="rover-sim", description="Multibody simulator for wheeled rovers on soft soil.",
        epilog="Exit codes: 0 ok, 1 compare: outside tolerance (or an internal error), 2 bad "
               "input or a diverged run, 130 interrupted (SIGINT), 143 terminated (SIGTERM).")
    ap.add_argument("--version", action="version",
                    version=f"rover-sim {__version__} (numpy {np.__version__})")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("run", help="simulate a scenario and write its trace",
                       description="Simulate a scenario, write the trace (.npz, DESIGN §6) and "
                                   "print a summary. A progress bar is shown on a terminal.")
    _scenario_opts(p)
    p.add_argument("-o", "--output", metavar="TRACE.npz", help="trace file (default: NAME.npz)")
    p.add_argument("--no-trace", action="store_true", help="print the summary only")
    p.add_argument("--terrain-from", metavar="TRACE.npz",
                   help="start on the deformable terrain another run left (its trace; the "
                        "scenario's [terrain] must be deformable with the same cell)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("sweep", help="test-bed slip sweep, one steady-state row per slip",
                       description="Run the scenario's [testbed] at each slip until steady state "
                                   "is detected; CSV columns slip, sinkage_m, drawbar_pull_N, "
                                   "torque_Nm, normal_load_N, steady, time_s, ...")
    _scenario_opts(p)
    p.add_argument("--slips", default="0,0.1,0.2,0.3,0.4,0.5,0.6",
                   help="comma-separated slip ratios in [-1, 1] (default: %(default)s)")
    p.add_argument("-o", "--output", metavar="OUT.csv", help="CSV file (default: stdout)")
    p.add_argument("--plot", metavar="OUT.png", help="also plot drawbar pull, torque, sinkage")
    p.add_argument("--jobs", type=_jobs, default=1, metavar="N",
                   help="processes (0: one per CPU; default 1)")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("wheel", help="steady-state single-wheel answer, CSV on stdout",
                       description="Sinkage, drawbar pull, torque and normal load of one wheel at "
                                   "steady state: the law's steady-state solver where it has one "
                                   "(bekker), else the dynamic test bed with this wheel.")
    p.add_argument("--law", default="bekker", help="contact law (default: %(default)s)")
    p.add_argument("--soil", required=True, metavar="PRESET_OR_FILE", help="soil preset or TOML file")
    p.add_argument("--radius", type=_positive, metavar="R", help="wheel radius [m]")
    p.add_argument("--width", type=_positive, metavar="B", help="wheel width [m]")
    p.add_argument("--load", type=_positive, metavar="W", help="wheel load [N]")
    p.add_argument("--slip", metavar="S[,S...]", help="slip ratio(s) in [-1, 1]")
    p.add_argument("--slip-angle", metavar="DEG[,DEG...]",
                   help="slip angle(s) β [deg]: one row per angle and slip (bekker solver)")
    p.add_argument("--grouser-height", type=_positive, metavar="M", help="grouser height [m]")
    p.add_argument("--grouser-count", type=int, metavar="N", help="number of grousers")
    p.add_argument("--conditions", metavar="FILE.csv",
                   help="one prediction per row of a measured-conditions CSV (README)")
    p.add_argument("--param", action="append", metavar="KEY=VALUE", help="a law parameter (repeatable)")
    p.add_argument("--gravity", type=_finite_nonneg, default=9.81,
                   help="m/s² (dynamic test bed, bulldozing)")
    p.add_argument("--dt", type=_positive, default=1e-3, help="s, dynamic test bed step")
    p.add_argument("--max-time", type=_positive, default=20.0, help="s, dynamic test bed limit")
    p.add_argument("--jobs", type=_jobs, default=1, metavar="N", help="processes (dynamic test bed)")
    p.add_argument("-o", "--output", metavar="OUT.csv", help="CSV file instead of stdout")
    p.set_defaults(func=cmd_wheel)

    p = sub.add_parser("fit", help="fit soil parameters to measured single-wheel conditions",
                       description="Bounded weighted least squares of the bekker steady state "
                                   "against a conditions CSV (README, Command line).")
    p.set_defaults(func=cmd_fit)
    p.add_argument("data", metavar="DATA.csv", help="measured conditions (training rows)")
    p.add_argument("--law", default="bekker", help="contact law (default: %(default)s; bekker only)")
    p.add_argument("--soil", required=True, metavar="START", help="start soil: preset or TOML file")
    p.add_argument("--fit", required=True, metavar="P1,P2,...",
                   help="parameters: n, k_c, k_phi, cohesion, phi (deg), K, K_y, c1, c2, n1, "
                        "density, sinkage_offset (m), n2 and n_beta where the soil has them")
    p.add_argument("--bound", action="append", metavar="NAME=LO:HI", help="a parameter's range")
    p.add_argument("--param", action="append", metavar="KEY=VALUE", help="a law parameter (repeatable)")
    p.add_argument("--weights", choices=("scale", "std"), default="scale",
                   help="σ of a residual: load/radius scales (default) or the rows' _std columns")
    p.add_argument("--scale", action="append", metavar="QUANTITY=A",
                   help="per-quantity scale a_q (σ = a_q × load, load×radius or radius)")
    p.add_argument("--test", metavar="TEST.csv", help="held-out rows in another file")
    p.add_argument("--holdout", type=float, metavar="FRACTION", help="hold out this share of the rows")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the --holdout split and of the extra --starts (default 0)")
    p.add_argument("--starts", type=int, default=1, metavar="N",
                   help="multi-start: the start soil and N-1 random starts, the best kept")
    p.add_argument("--gravity", type=float, default=9.81, help="m/s² (bulldozing)")
    p.add_argument("-o", "--output", required=True, metavar="FITTED.toml", help="the fitted soil file")
    p.add_argument("--plot", metavar="FIT.png", help="measured against predicted")
    p.add_argument("-v", "--verbose", action="store_true", help="also print the residual per point")

    p = sub.add_parser("plot", help="plot a trace (slip, sinkage, forces per wheel, base path)")
    p.add_argument("trace", help="trace .npz")
    p.add_argument("-o", "--output", required=True, metavar="OUT.png")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("play", help="meshcat playback of a trace, live or as one HTML page")
    p.add_argument("trace", help="trace .npz")
    p.add_argument("--html", metavar="OUT.html", help="write a standalone page instead of serving")
    p.add_argument("--open", action="store_true", help="open the live page in a browser")
    p.add_argument("--seconds", type=_positive, help="serve this long, then stop (default: Ctrl-C)")
    p.set_defaults(func=cmd_play)

    p = sub.add_parser("compare", help="compare two traces channel by channel (regression check)",
                       description="Compare trace A (obtained) with trace B (expected) per channel "
                                   "and wheel against absolute tolerances (rover_sim.testing."
                                   "TOLERANCES); print the report. Exit 0 within tolerance, 1 "
                                   "outside, 2 bad input (missing file, not a trace, different "
                                   "wheels, shapes or time grids).")
    p.add_argument("obtained", metavar="A.npz", help="the trace under test")
    p.add_argument("expected", metavar="B.npz", help="the reference (e.g. a golden trace)")
    p.add_argument("--tol", action="append", metavar="CHANNEL=VALUE",
                   help="override one channel's absolute tolerance, e.g. wheel_force=0.01 "
                        "(repeatable)")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("study", help="grid, cases or Monte Carlo of scenario variations, one table",
                       description="Run a study file's variations of a scenario (README, Studies) "
                                   "on local processes or a Dask cluster; one row per run in a "
                                   "CSV (and Parquet); a rerun runs only the missing rows.")
    p.add_argument("study", metavar="STUDY.toml", help="study file")
    p.add_argument("-o", "--output", metavar="OUT.csv", help="results table (default: NAME.csv)")
    p.add_argument("--jobs", type=_jobs, metavar="N", help="local worker processes (0: one per "
                   "CPU; default 1)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask scheduler")
    p.add_argument("--keep-traces", action="store_true", help="write each run's trace beside the table")
    p.add_argument("--retry-failed", action="store_true", help="rerun the rows whose status is failed")
    p.add_argument("--plot", metavar="OUT.png", help="line, heat map or histogram of a metric")
    p.add_argument("--plot-metric", metavar="COLUMN", help="the column --plot draws")
    p.set_defaults(func=cmd_study)

    p = sub.add_parser("check", help="validate a scenario, build its model, print a summary")
    _scenario_opts(p)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("laws", help="contact laws with their parameters, defaults and units")
    p.set_defaults(func=cmd_laws)
    p = sub.add_parser("soils", help="soil presets with units and sources")
    p.add_argument("--toml", metavar="PRESET", help="print that preset as a soil file")
    p.set_defaults(func=cmd_soils)
    p = sub.add_parser("schema", help="every scenario table and key, with defaults and units")
    p.set_defaults(func=cmd_schema)
    return ap


def _dispatch(args) -> int:
    bad = _bad_input()
    try:
        return args.func(args)
    except bad as exc:
        print(f"rover-sim: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        raise
    except MemoryError:
        print("rover-sim: out of memory (a smaller sim.duration, a larger record.every, or "
              "smaller input files)", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - a bug: one line, never a traceback
        text = " ".join(str(exc).split())[:300]
        print(f"rover-sim: internal error: {type(exc).__name__}: {text} (please report it, with "
              "the command line)", file=sys.stderr)
        return 1


def _on_sigterm(signum, frame) -> None:
    raise Terminated()


def _sigterm_handler():
    """Install the SIGTERM handler (main thread only); returns what to restore, or None."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _on_sigterm)


def main(argv: Sequence[str] | None = None) -> int:
    """The ``rover-sim`` command; returns the exit code (0, 1, 2, 130 or 143)."""
    import signal

    parser = make_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors (argparse prints them)
        return int(exc.code or 0)
    previous = _sigterm_handler()
    try:
        return _dispatch(args)
    except Terminated:  # unwound like Ctrl-C: temporary files removed, workers stopped
        print("rover-sim: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:  # every output is written atomically: nothing partial is left
        print("rover-sim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `rover-sim soils | head`
        sys.stderr.close()
        return 0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
