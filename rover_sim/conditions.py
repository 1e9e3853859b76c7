r"""Measured single-wheel test conditions: the CSV format, and one steady-state prediction per row.

The format (DESIGN §8, "Measured single-wheel data"; README, "Measured conditions").  One row per
test condition, comma-separated, a header line naming the columns (any order; unknown columns are
kept in the file but ignored):

    id                 text, unique                       the row's name, kept in every output row
    radius_m           m, > 0                             wheel radius (to the rim; grousers extra)
    width_m            m, > 0                             wheel width
    load_N             N, > 0                             vertical load the soil carries
    slip               -, in [−1, 1]                      slip ratio (Wong, DESIGN §3): driving
                                                          s = (rω − v_t)/(rω), skid (rω − v_t)/v_t,
                                                          v_t the speed along the wheel's heading
    slip_angle_deg     deg, in (−90, 90)                  β = atan2(v_l, |v_t|)
    grouser_height_m   m, ≥ 0      (optional, default 0)  grouser (lug) height
    grouser_count      -, ≥ 0 int  (optional, default 0)  grousers around the rim

and any of the measured quantities, each with an optional ``<name>_std`` (one standard deviation,
same unit), an empty cell meaning "not measured in this row":

    drawbar_pull_N     N      net traction along the heading t (> 0: the wheel pulls forward)
    sinkage_m          m      depth of the lowest rim point below the undisturbed surface
    torque_Nm          N·m    the torque the motor supplies about the axle
    lateral_force_N    N      F_l along l = n × t of the contact frame (DESIGN §3): a wheel
                              sliding towards +l (β > 0) is pushed back, F_l < 0

A prediction (:func:`predict`) is the Bekker/Wong–Reece steady state of each row
(:func:`contact_laws.bekker.steady_state`: the sinkage at which the soil carries ``load_N`` at that
slip and slip angle); rows with the same wheel, load, slip angle and grousers are solved together.

Bad input raises :class:`ConditionsError`, one line ``"<file>: <field>: <problem>"`` (row numbers
count the header as line 1, as an editor does).
"""
from __future__ import annotations

import csv
import hashlib
import inspect
import io
import math
import os
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["ConditionsError", "Conditions", "REQUIRED", "OPTIONAL", "QUANTITIES", "read_conditions",
           "predict", "predictions_csv", "steady_state_options", "PREDICTED_COLUMNS"]

REQUIRED = ("id", "radius_m", "width_m", "load_N", "slip", "slip_angle_deg")
OPTIONAL = ("grouser_height_m", "grouser_count")
QUANTITIES = ("drawbar_pull_N", "sinkage_m", "torque_Nm", "lateral_force_N")
PREDICTED_COLUMNS = ("slip", "sinkage_m", "drawbar_pull_N", "torque_Nm", "normal_load_N", "steady",
                     "id", "slip_angle_deg", "lateral_force_N")


class ConditionsError(ValueError):
    """A bad conditions file; the message is one line ``"<file>: <field>: <problem>"``."""

    def __init__(self, origin: str, field_name: str, problem: str):
        problem = " ".join(str(problem).split())
        super().__init__(f"{origin}: {field_name}: {problem}")
        self.origin, self.field, self.problem = str(origin), field_name, problem


@dataclass(frozen=True)
class Conditions:
    """The rows of a conditions file, SI units and radians; measured values NaN where absent."""

    file: str
    ids: tuple[str, ...]
    radius: np.ndarray            # m
    width: np.ndarray             # m
    load: np.ndarray              # N
    slip: np.ndarray              # -
    slip_angle: np.ndarray        # rad
    grouser_height: np.ndarray    # m
    grouser_count: np.ndarray     # -
    measured: Mapping[str, np.ndarray] = field(default_factory=dict)   # quantity -> (n,) or NaN
    std: Mapping[str, np.ndarray] = field(default_factory=dict)        # quantity -> (n,) or NaN
    sha256: str = ""

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def quantities(self) -> tuple[str, ...]:
        """The measured quantities with at least one value, in the order of :data:`QUANTITIES`."""
        return tuple(q for q in QUANTITIES if q in self.measured and np.isfinite(self.measured[q]).any())

    @property
    def n_values(self) -> int:
        """The measured values over all rows and quantities (each one an observation a fit has)."""
        return sum(int(np.count_nonzero(np.isfinite(self.measured[q]))) for q in self.quantities)

    def subset(self, index) -> "Conditions":
        """The rows ``index`` (an integer array or a boolean mask), same file and hash."""
        idx = np.arange(len(self))[np.asarray(index)]
        take = lambda a: np.asarray(a)[idx].copy()  # noqa: E731
        return replace(self, ids=tuple(self.ids[i] for i in idx), radius=take(self.radius),
                       width=take(self.width), load=take(self.load), slip=take(self.slip),
                       slip_angle=take(self.slip_angle), grouser_height=take(self.grouser_height),
                       grouser_count=take(self.grouser_count),
                       measured={q: take(v) for q, v in self.measured.items()},
                       std={q: take(v) for q, v in self.std.items()})

    def norm(self, quantity: str) -> np.ndarray:
        """The scale that makes ``quantity`` dimensionless per row: the load for forces, load ×
        radius for torque, the radius for sinkage."""
        return {"drawbar_pull_N": self.load, "lateral_force_N": self.load,
                "torque_Nm": self.load * self.radius, "sinkage_m": self.radius}[quantity]


# ---------------------------------------------------------------------------------- reading
def _number(origin: str, line: int, col: str, text: str, required: bool) -> float:
    text = text.strip()
    if text == "":
        if required:
            raise ConditionsError(origin, col, f"line {line}: empty (a value is required)")
        return math.nan
    try:
        x = float(text)
    except ValueError:
        raise ConditionsError(origin, col, f"line {line}: not a number: {text!r}") from None
    if not math.isfinite(x):
        raise ConditionsError(origin, col, f"line {line}: not finite: {text!r}")
    return x


def _check(origin: str, col: str, values: np.ndarray, lines: Sequence[int], ok, what: str) -> None:
    bad = np.flatnonzero(~ok(values))
    if bad.size:
        i = int(bad[0])
        raise ConditionsError(origin, col, f"line {lines[i]}: {values[i]:g} {what}")


def read_conditions(path: str | os.PathLike) -> Conditions:
    """Read and validate a conditions CSV (module docstring); :class:`ConditionsError` if bad."""
    origin = os.fspath(path)
    from .fileio import InputError, max_bytes, read_input

    try:  # a regular file of bounded size (the project's one bounded reader); its bytes are hashed
        raw = read_input(origin, "file", max_bytes("table"))
    except InputError as exc:
        raise ConditionsError(origin, "file", exc.problem) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConditionsError(origin, "file", f"not UTF-8 text (byte {exc.start})") from None
    rows = [r for r in csv.reader(io.StringIO(text))]
    lines = [i + 1 for i, r in enumerate(rows) if any(c.strip() for c in r)]
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise ConditionsError(origin, "header", "empty file (no header line)")
    head = [h.strip() for h in rows[0]]
    for h in head:
        if head.count(h) > 1:
            raise ConditionsError(origin, h, "column given twice")
    for col in REQUIRED:
        if col not in head:
            raise ConditionsError(origin, col, "missing column (required: " + ", ".join(REQUIRED) + ")")
    body, body_lines = rows[1:], lines[1:]
    if not body:
        raise ConditionsError(origin, "rows", "no data rows")
    for r, ln in zip(body, body_lines):
        if len(r) != len(head):
            raise ConditionsError(origin, "row", f"line {ln}: {len(r)} cells, the header has {len(head)}")
    at = {h: i for i, h in enumerate(head)}
    ids = tuple(r[at["id"]].strip() for r in body)
    for i, name in enumerate(ids):
        if not name:
            raise ConditionsError(origin, "id", f"line {body_lines[i]}: empty")
        if ids.index(name) != i:
            raise ConditionsError(origin, "id", f"line {body_lines[i]}: {name!r} given twice")

    def column(col: str, required: bool, default: float = math.nan) -> np.ndarray:
        if col not in at:
            return np.full(len(body), default)
        v = np.array([_number(origin, ln, col, r[at[col]], required) for r, ln in zip(body, body_lines)])
        return np.where(np.isnan(v), default, v) if not required else v

    num = {c: column(c, True) for c in REQUIRED[1:]}
    num.update({c: column(c, False, 0.0) for c in OPTIONAL})
    positive = lambda v: v > 0.0  # noqa: E731
    for c in ("radius_m", "width_m", "load_N"):
        _check(origin, c, num[c], body_lines, positive, "must be > 0")
    _check(origin, "slip", num["slip"], body_lines, lambda v: np.abs(v) <= 1.0, "outside [-1, 1]")
    _check(origin, "slip_angle_deg", num["slip_angle_deg"], body_lines, lambda v: np.abs(v) < 90.0,
           "outside (-90, 90) deg")
    _check(origin, "grouser_height_m", num["grouser_height_m"], body_lines, lambda v: v >= 0.0,
           "must be >= 0")
    _check(origin, "grouser_count", num["grouser_count"], body_lines,
           lambda v: (v >= 0.0) & (v == np.round(v)), "must be a whole number >= 0")
    measured, std = {}, {}
    for q in QUANTITIES:
        if q in at:
            measured[q] = column(q, False)
        if f"{q}_std" in at:
            if q not in at:
                raise ConditionsError(origin, f"{q}_std", f"given without the column {q}")
            std[q] = column(f"{q}_std", False)
            _check(origin, f"{q}_std", std[q], body_lines, lambda v: ~(v < 0.0), "must be >= 0")
    return Conditions(origin, ids, num["radius_m"], num["width_m"], num["load_N"], num["slip"],
                      np.radians(num["slip_angle_deg"]), num["grouser_height_m"],
                      num["grouser_count"], measured, std, hashlib.sha256(raw).hexdigest())


# ------------------------------------------------------------------------------- predicting
def _solver():
    from contact_laws.bekker import steady_state

    return steady_state


def steady_state_options(law) -> dict[str, Any]:
    """The keyword arguments of :func:`contact_laws.bekker.steady_state` that ``law`` (a
    :class:`~contact_laws.bekker.BekkerLaw`) sets: every law parameter the solver also takes
    (``rear_ratio``, ``lateral``, ``bulldozing`` and any model switch the law adds)."""
    accepted = set(inspect.signature(_solver()).parameters)
    names = [f.name for f in getattr(law, "__dataclass_fields__", {}).values()]
    skip = {"soil", "n_quad"}          # the solver keeps its own, finer rule
    return {k: getattr(law, k) for k in names if k in accepted and k not in skip}


def solver_accepts(name: str) -> bool:
    """True when the steady-state solver takes the keyword ``name`` (a feature this version has)."""
    return name in inspect.signature(_solver()).parameters


def predict(cond: Conditions, soil, options: Mapping[str, Any] | None = None,
            gravity: float = 9.81) -> dict[str, np.ndarray]:
    """The steady-state prediction of every row of ``cond`` for ``soil``.

    ``options``: keyword arguments of :func:`contact_laws.bekker.steady_state` (see
    :func:`steady_state_options`).  Grousers go to the solver as ``grouser_height`` [m] and
    ``grouser_count`` when it takes them; a row with grousers on a solver without them raises
    :class:`ConditionsError` (a wheel the model cannot represent is not silently made smooth).
    Returns (n,) arrays ``sinkage_m, drawbar_pull_N, torque_Nm, lateral_force_N, normal_load_N``
    (NaN where the load is not carried within z ≤ r) and ``converged`` (bool).
    """
    solve = _solver()
    opts = dict(options or {})
    grousers = solver_accepts("grouser_height") and solver_accepts("grouser_count")
    if not grousers and np.any(cond.grouser_height > 0.0):
        i = int(np.flatnonzero(cond.grouser_height > 0.0)[0])
        raise ConditionsError(cond.file, "grouser_height_m",
                              f"row {cond.ids[i]!r}: this version of the bekker law has no grouser "
                              "model (remove the column to predict the wheel as smooth)")
    n = len(cond)
    out = {k: np.full(n, np.nan) for k in ("sinkage_m", "drawbar_pull_N", "torque_Nm",
                                           "lateral_force_N", "normal_load_N")}
    out["converged"] = np.zeros(n, bool)
    keys = np.stack([cond.radius, cond.width, cond.load, cond.slip_angle, cond.grouser_height,
                     cond.grouser_count], axis=1)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    for g in range(int(group.max()) + 1):
        idx = np.flatnonzero(group.reshape(-1) == g)
        i0 = idx[0]
        kw = dict(opts)
        if grousers:
            kw["grouser_height"] = float(cond.grouser_height[i0])
            kw["grouser_count"] = int(cond.grouser_count[i0])
        res = solve(soil, float(cond.radius[i0]), float(cond.width[i0]), float(cond.load[i0]),
                    cond.slip[idx], beta=float(cond.slip_angle[i0]), gravity=gravity, **kw)
        for k in ("sinkage_m", "drawbar_pull_N", "torque_Nm", "lateral_force_N", "normal_load_N"):
            out[k][idx] = res[k]
        out["converged"][idx] = res["converged"]
    return out


def smooth_by_default(cond: Conditions) -> int:
    """Rows that give a grouser height without a grouser count: the law predicts them as smooth
    wheels (the CLI warns)."""
    return int(np.count_nonzero((cond.grouser_height > 0.0) & (cond.grouser_count == 0)))


def predictions_csv(cond: Conditions, pred: Mapping[str, np.ndarray]) -> str:
    """The prediction table: the steady-state columns of DESIGN §6 in their order, ``steady``,
    then ``id``, ``slip_angle_deg`` and ``lateral_force_N``; one row per condition, in order."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(PREDICTED_COLUMNS)
    for i in range(len(cond)):
        vals = {"slip": cond.slip[i], "id": cond.ids[i], "slip_angle_deg": math.degrees(cond.slip_angle[i]),
                "steady": "1" if pred["converged"][i] else "0"}
        vals.update({k: pred[k][i] for k in ("sinkage_m", "drawbar_pull_N", "torque_Nm",
                                              "normal_load_N", "lateral_force_N")})
        w.writerow([v if isinstance(v, str) else f"{v:.10g}" for v in (vals[c] for c in PREDICTED_COLUMNS)])
    return buf.getvalue()
