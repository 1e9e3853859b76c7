r"""``rover-sim fit``: soil parameters from measured single-wheel conditions, by weighted least squares.

Model.  Each row i of a conditions file (:mod:`rover_sim.conditions`) is predicted by the Bekker /
Wong–Reece steady state (:func:`contact_laws.bekker.steady_state`) with the soil θ being fitted:
y_iq(θ) for each measured quantity q (drawbar pull, sinkage, torque, lateral force).

Residuals (dimensionless).  For every measured value,

    e_iq = (y_iq(θ) − m_iq) / σ_iq

with, by default (``weights = "scale"``), σ_iq = a_q · N_iq, where N_iq is the row's natural scale:
the load W_i for the forces, W_i r_i for the torque and the radius r_i for the sinkage (so
e = 0.1 is a force error of 10 % of the load or a sinkage error of 10 % of the radius), and a_q a
per-quantity scale (default 1; ``--scale sinkage_m=0.1`` makes sinkage errors count ten times
more).  With ``weights = "std"`` σ_iq is the row's ``<q>_std`` where given and > 0 (then e is in
standard deviations), else the scale above.  A prediction the model cannot make (the load is not
carried within z ≤ r) gives e = 10 for each of its quantities and is counted.

Estimate.  θ̂ = argmin ½ Σ e² within bounds, by ``scipy.optimize.least_squares`` (trust-region
reflective).  Positive moduli (k_φ, K, K_y) are searched in log10; every parameter is mapped
onto u ∈ [0, 1] over its bounds so that one difference step (1e-4 of the range) suits all.

Uncertainty (Gauss–Newton, e.g. Seber & Wild, *Nonlinear Regression*, 1989, §2.1): with J the
Jacobian of e at θ̂ in the search variables u, m residuals and p parameters,

    s² = Σ e² / (m − p),        Cov(u) = s² (Jᵀ J)⁺,        σ_θ = |dθ/du| σ_u

(the covariance scaled by the residual variance, so that it does not rely on the weights being
true standard deviations).  A parameter that ends on an active bound, or within 1 % of its search
range from one, is flagged: its σ is then not meaningful (the constraint, not the data, holds it).

Held-out error.  On rows not used in the fit, per quantity, RMS(y − m) beside the RMS of the
training-mean baseline (predict every held-out row by the mean of that quantity over the training
rows); ratio < 1 means the model predicts better than knowing only the training average.

Sinkage datum.  ``sinkage_offset`` [m] is a parameter of the measurement, not of the soil:
predicted sinkage + offset is compared with the measured one (a testbed whose zero of sinkage is
uncertain).  It is reported with the fit and written in the fitted file's provenance, not as a soil
key.  The fit warns (``FitResult.warnings``, and sets ``FitResult.datum_dominates``) when the offset
exceeds the model's own median sinkage over the training rows: the datum, not the soil, then
carries most of the measured sinkage, and the sinkage moduli are fitted to the slip trend alone
(the CMU β = 0 rows do this: 1 mm of model sinkage under an 18 mm offset, README "Validation").
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .conditions import QUANTITIES, Conditions, predict

__all__ = ["FitError", "ParamSpec", "FitResult", "PARAMS", "parse_params", "fit", "holdout_split",
           "heldout_errors", "fitted_toml", "summary_text", "plot_fit", "UNFIT_RESIDUAL"]

UNFIT_RESIDUAL = 10.0     # e of a prediction the model cannot make (load not carried)
AT_BOUND = 1e-2           # fraction of the search range from a bound at which a parameter is flagged
DIFF_STEP = 1e-4          # difference step in u (fraction of the parameter's search range)
SOLVER_RTOL = 1e-10       # |ln F_n − ln W| of the steady-state solver inside a fit (smooth residuals)


class FitError(ValueError):
    """Bad fit input; one line ``"<origin>: <field>: <problem>"``."""

    def __init__(self, origin: str, field_name: str, problem: str):
        problem = " ".join(str(problem).split())
        super().__init__(f"{origin}: {field_name}: {problem}")
        self.origin, self.field, self.problem = origin, field_name, problem


@dataclass(frozen=True)
class ParamSpec:
    """One fitted parameter: its name on the command line, the Soil field it sets (None for the
    sinkage datum), unit, default bounds (in that unit) and whether it is searched in log10."""

    name: str
    soil_field: str | None
    unit: str
    lo: float
    hi: float
    log: bool = False
    deg: bool = False        # given in degrees, stored in radians

    def to_soil_value(self, v: float) -> float:
        return math.radians(v) if self.deg else v

    def from_soil(self, soil) -> float:
        if self.soil_field is None:
            return 0.0
        v = getattr(soil, self.soil_field)
        if v is None and self.soil_field == "n2":   # the skid exponent defaults to −n1 (bekker)
            v = -soil.n1
        v = float(v)
        return math.degrees(v) if self.deg else v


PARAMS: dict[str, ParamSpec] = {p.name: p for p in (
    ParamSpec("n", "n", "-", 0.2, 2.0),
    ParamSpec("k_c", "k_c", "N/m^(n+1)", 0.0, 1e6),
    ParamSpec("k_phi", "k_phi", "N/m^(n+2)", 1e3, 1e9, log=True),
    ParamSpec("cohesion", "cohesion", "Pa", 0.0, 2e4),
    ParamSpec("phi", "friction_angle", "deg", 10.0, 55.0, deg=True),
    ParamSpec("K", "K", "m", 1e-4, 0.2, log=True),
    ParamSpec("K_y", "K_y", "m", 1e-4, 0.2, log=True),
    ParamSpec("c1", "c1", "-", 0.02, 0.9),
    ParamSpec("c2", "c2", "-", -0.5, 0.9),
    ParamSpec("n1", "n1", "-", -0.5, 1.0),
    ParamSpec("n2", "n2", "-", -0.5, 1.5),         # skid-side slip–sinkage (soils that have it)
    ParamSpec("n_beta", "n_beta", "-", 0.0, 2.0),   # slip-angle sinkage exponent (likewise)
    ParamSpec("density", "density", "kg/m³", 500.0, 3000.0),
    ParamSpec("sinkage_offset", None, "m", -0.03, 0.03),
)}
_ALIASES = {"friction_angle_deg": "phi", "friction_angle": "phi", "c": "cohesion"}


def _soil_numeric_fields(soil) -> list[str]:
    return [f.name for f in dataclasses.fields(soil)
            if f.name not in ("name", "source", "notes", "extras") and
            isinstance(getattr(soil, f.name), (int, float))]


def parse_params(text: str, soil, bounds: Sequence[str] = (), option: str = "--fit") -> list[ParamSpec]:
    """The parameters of ``--fit a,b,c`` with any ``--bound NAME=LO:HI`` applied.

    Known names: :data:`PARAMS` (and the aliases ``friction_angle_deg``, ``c``); any other numeric
    field of the soil (one a newer law adds) may be fitted when ``--bound`` gives its range.
    """
    names = [_ALIASES.get(t.strip(), t.strip()) for t in text.split(",") if t.strip()]
    if not names:
        raise FitError(option, "parameters", "no parameter given")
    given: dict[str, tuple[float, float]] = {}
    for b in bounds:
        key, sep, rng = b.partition("=")
        lo_s, sep2, hi_s = rng.partition(":")
        key = _ALIASES.get(key.strip(), key.strip())
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            raise FitError("--bound", key or b, f"expected NAME=LO:HI, got {b!r}") from None
        if not (sep and sep2 and lo < hi and math.isfinite(lo) and math.isfinite(hi)):
            raise FitError("--bound", key, f"expected NAME=LO:HI with LO < HI, got {b!r}")
        if key not in names:
            raise FitError("--bound", key, f"not among the fitted parameters ({', '.join(names)})")
        given[key] = (lo, hi)
    extra = set(_soil_numeric_fields(soil)) - {p.soil_field for p in PARAMS.values()}
    known = {k for k, p in PARAMS.items() if p.soil_field is None or hasattr(soil, p.soil_field)}
    out = []
    for n in names:
        if names.count(n) > 1:
            raise FitError(option, n, "given twice")
        if n in PARAMS and (PARAMS[n].soil_field is None or hasattr(soil, PARAMS[n].soil_field)):
            spec = PARAMS[n]
        elif n in extra:
            if n not in given:
                raise FitError(option, n, "a soil field without default bounds: give --bound "
                                          f"{n}=LO:HI")
            spec = ParamSpec(n, n, "", *given[n])
        else:
            raise FitError(option, n, "unknown parameter (known: " + ", ".join(
                sorted(known | extra)) + ")")
        if n in given:
            spec = dataclasses.replace(spec, lo=given[n][0], hi=given[n][1])
        if spec.log and spec.lo <= 0.0:
            raise FitError("--bound", n, f"searched in log10: the lower bound must be > 0, got {spec.lo:g}")
        out.append(spec)
    return out


# ------------------------------------------------------------------------------- the model
def _to_u(spec: ParamSpec, v: float) -> float:
    if spec.log:
        return (math.log10(v) - math.log10(spec.lo)) / (math.log10(spec.hi) - math.log10(spec.lo))
    return (v - spec.lo) / (spec.hi - spec.lo)


def _from_u(spec: ParamSpec, u: float) -> float:
    if spec.log:
        return 10.0 ** (math.log10(spec.lo) + u * (math.log10(spec.hi) - math.log10(spec.lo)))
    return spec.lo + u * (spec.hi - spec.lo)


def _dv_du(spec: ParamSpec, v: float) -> float:
    if spec.log:
        return v * math.log(10.0) * (math.log10(spec.hi) - math.log10(spec.lo))
    return spec.hi - spec.lo


def soil_with(soil, specs: Sequence[ParamSpec], values: Sequence[float]):
    """``soil`` with the fitted values set (the sinkage datum excluded); ParameterError if the
    combination is not a valid soil."""
    kw = {s.soil_field: s.to_soil_value(v) for s, v in zip(specs, values) if s.soil_field}
    if "K" in kw and "K_y" not in kw and soil.K_y == soil.K:
        kw["K_y"] = kw["K"]          # K_y defaulted to K: let it follow
    return dataclasses.replace(soil, **kw) if kw else soil


def _offset(specs, values) -> float:
    return sum(v for s, v in zip(specs, values) if s.name == "sinkage_offset")


def model(cond: Conditions, soil, options: Mapping[str, Any], offset: float = 0.0,
          gravity: float = 9.81) -> dict[str, np.ndarray]:
    """Predictions of every row (:func:`rover_sim.conditions.predict`), sinkage + ``offset``."""
    pred = predict(cond, soil, options, gravity)
    pred["sinkage_m"] = pred["sinkage_m"] + offset
    return pred


def sigmas(cond: Conditions, weights: str, scales: Mapping[str, float]) -> dict[str, np.ndarray]:
    """σ_iq of the module docstring per quantity (NaN where the quantity is not measured)."""
    out = {}
    for q in cond.quantities:
        s = scales.get(q, 1.0) * cond.norm(q)
        if weights == "std" and q in cond.std:
            st = cond.std[q]
            s = np.where(np.isfinite(st) & (st > 0.0), st, s)
        out[q] = np.where(np.isfinite(cond.measured[q]), s, np.nan)
    return out


def residuals(cond: Conditions, pred: Mapping[str, np.ndarray], sig: Mapping[str, np.ndarray]):
    """The stacked e_iq (quantity-major, measured entries only) and the count of unfit ones."""
    parts, bad = [], 0
    for q, s in sig.items():
        m = np.isfinite(cond.measured[q])
        e = (pred[q][m] - cond.measured[q][m]) / s[m]
        bad += int(np.count_nonzero(~np.isfinite(e)))
        parts.append(np.where(np.isfinite(e), e, UNFIT_RESIDUAL))
    return np.concatenate(parts) if parts else np.zeros(0), bad


# ---------------------------------------------------------------------------------- result
@dataclass
class FitResult:
    specs: list[ParamSpec]
    start: dict[str, float]
    values: dict[str, float]
    sigma: dict[str, float]
    at_bound: dict[str, str]           # name -> "lower" / "upper" (only the flagged ones)
    soil: Any                          # the fitted Soil
    sinkage_offset: float              # m
    predictions: dict[str, np.ndarray]
    residuals: dict[str, np.ndarray]   # quantity -> e per row (NaN where not measured)
    rms: dict[str, float]              # quantity -> RMS(y − m) in its unit over the training rows
    s2: float
    n_rows: int
    n_residuals: int
    n_unfit: int
    cost: float
    nfev: int
    success: bool
    message: str
    seconds: float
    weights: str
    scales: dict[str, float]
    options: dict[str, Any] = field(default_factory=dict)
    correlation: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    datum_dominates: bool = False   # the sinkage datum carries the sinkage (module docstring)


def fit(cond: Conditions, soil, specs: Sequence[ParamSpec], options: Mapping[str, Any] | None = None,
        weights: str = "scale", scales: Mapping[str, float] | None = None, gravity: float = 9.81,
        start: Mapping[str, float] | None = None, max_nfev: int = 200, starts: int = 1,
        seed: int = 0) -> FitResult:
    """Fit ``specs`` of ``soil`` to the measured values of ``cond`` (module docstring).

    ``starts`` > 1: a multi-start search (Wong–Reece fits have local minima): the start soil,
    then ``starts − 1`` starts drawn uniformly in the middle 90 % of each search range from
    ``numpy.random.default_rng(seed)``; the least-squares solution of lowest cost is kept.
    """
    from scipy.optimize import least_squares

    from contact_laws.base import ParameterError

    t0 = time.perf_counter()
    opts = dict(options or {})
    opts.setdefault("rtol", SOLVER_RTOL)
    scales = dict(scales or {})
    if weights not in ("scale", "std"):
        raise FitError("--weights", "weights", f"'scale' or 'std', got {weights!r}")
    qs = cond.quantities
    if not qs:
        raise FitError(cond.file, "columns", "no measured values (give any of " + ", ".join(QUANTITIES) + ")")
    for q in scales:
        if q not in QUANTITIES:
            raise FitError("--scale", q, "unknown quantity (known: " + ", ".join(QUANTITIES) + ")")
        if not (scales[q] > 0.0 and math.isfinite(scales[q])):
            raise FitError("--scale", q, f"must be > 0, got {scales[q]!r}")
    used = np.zeros(len(cond), bool)
    for q in qs:
        used |= np.isfinite(cond.measured[q])
    p = len(specs)
    n_rows = int(np.count_nonzero(used))
    sig = sigmas(cond, weights, scales)
    m_res = cond.n_values
    # a least-squares fit needs more measured values than parameters (each row's quantities
    # are separate observations: three quantities of three rows fix up to eight parameters)
    if m_res <= p:
        raise FitError(cond.file, "rows", f"{n_rows} rows with measured values ({m_res} values) "
                                          f"for {p} parameters: too few to fit")
    x0 = {}
    for s in specs:
        v = float(start[s.name]) if start and s.name in start else s.from_soil(soil)
        x0[s.name] = min(max(v, s.lo), s.hi)
    u0 = np.array([_to_u(s, x0[s.name]) for s in specs])

    def values_of(u):
        return [_from_u(s, float(min(max(ui, 0.0), 1.0))) for s, ui in zip(specs, u)]

    calls = [0]      # model evaluations, the Jacobian's differences included (scipy's nfev omits them)

    def fun(u):
        calls[0] += 1
        vals = values_of(u)
        try:
            sl = soil_with(soil, specs, vals)
        except ParameterError as exc:
            raise FitError("--fit", exc.field, f"the search reached an invalid soil ({exc}); "
                                               "narrow it with --bound") from None
        pred = model(cond, sl, opts, _offset(specs, vals), gravity)
        e, _ = residuals(cond, pred, sig)
        return e

    if starts < 1:
        raise FitError("--starts", "starts", f"must be >= 1, got {starts!r}")
    rng = np.random.default_rng(seed)
    inits = [u0] + [rng.uniform(0.05, 0.95, p) for _ in range(starts - 1)]
    res = None
    for ui in inits:
        r_i = least_squares(fun, ui, bounds=(np.zeros(p), np.ones(p)), method="trf", x_scale=1.0,
                            diff_step=DIFF_STEP, max_nfev=max_nfev)
        if res is None or r_i.cost < res.cost:
            res = r_i
    vals = values_of(res.x)
    soil_fit = soil_with(soil, specs, vals)
    pred = model(cond, soil_fit, opts, _offset(specs, vals), gravity)
    e, n_unfit = residuals(cond, pred, sig)
    m = e.size
    s2 = float(e @ e / (m - p))
    J = res.jac
    cov_u = s2 * np.linalg.pinv(J.T @ J)
    sd_u = np.sqrt(np.maximum(np.diag(cov_u), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_u / np.outer(sd_u, sd_u)
    values = {s.name: v for s, v in zip(specs, vals)}
    sigma = {s.name: abs(_dv_du(s, v)) * su for s, v, su in zip(specs, vals, sd_u)}
    flagged = {}
    for s, u, act in zip(specs, res.x, res.active_mask):
        if u <= AT_BOUND or act < 0:
            flagged[s.name] = "lower"
        elif u >= 1.0 - AT_BOUND or act > 0:
            flagged[s.name] = "upper"
    per_q, rms = {}, {}
    for q in qs:
        mq = np.isfinite(cond.measured[q])
        per_q[q] = np.where(mq, (pred[q] - cond.measured[q]) / sig[q], np.nan)
        d = (pred[q] - cond.measured[q])[mq]
        rms[q] = float(np.sqrt(np.nanmean(d ** 2))) if d.size else math.nan
    return FitResult(list(specs), x0, values, sigma, flagged, soil_fit, _offset(specs, vals), pred,
                     per_q, rms, s2, n_rows, m, n_unfit, float(res.cost), int(calls[0]),
                     bool(res.success), str(res.message), time.perf_counter() - t0, weights, scales,
                     {k: v for k, v in opts.items()}, corr,
                     *_datum_check(cond, specs, _offset(specs, vals), pred))


def _datum_check(cond: Conditions, specs, offset: float, pred) -> tuple[list[str], bool]:
    """(warnings, dominates): whether a fitted ``sinkage_offset`` exceeds the model's own median
    sinkage over the rows with a measured sinkage, and the warning that says so (module docstring,
    "Sinkage datum")."""
    if not any(s.name == "sinkage_offset" for s in specs) or "sinkage_m" not in cond.measured:
        return [], False
    mq = np.isfinite(cond.measured["sinkage_m"]) & np.isfinite(pred["sinkage_m"])
    if not mq.any():
        return [], False
    z_model = float(np.median(pred["sinkage_m"][mq] - offset))
    if abs(offset) <= z_model:
        return [], False
    return [f"sinkage_offset {_fmt(offset)} m exceeds the model's own median sinkage "
            f"{_fmt(z_model)} m over the training rows: the datum carries most of the measured "
            "sinkage, so the sinkage parameters are fitted to its trend with slip alone"], True


# ------------------------------------------------------------------------------- held out
def holdout_split(cond: Conditions, fraction: float, seed: int) -> tuple[Conditions, Conditions]:
    """A random split: round(fraction · n) rows (at least 1, at most n − 1) held out, the permutation
    drawn from ``numpy.random.default_rng(seed)`` (the same seed gives the same split)."""
    if not (0.0 < fraction < 1.0):
        raise FitError("--holdout", "fraction", f"must be in (0, 1), got {fraction!r}")
    n = len(cond)
    if n < 2:
        raise FitError(cond.file, "rows", f"{n} row: nothing to hold out")
    k = min(max(int(round(fraction * n)), 1), n - 1)
    perm = np.random.default_rng(seed).permutation(n)
    test = np.zeros(n, bool)
    test[perm[:k]] = True
    return cond.subset(~test), cond.subset(test)


def heldout_errors(result: FitResult, train: Conditions, test: Conditions,
                   gravity: float = 9.81) -> dict[str, dict[str, float]]:
    """Per quantity on the held-out rows: ``rms`` (model), ``baseline_rms`` (training mean),
    ``ratio``, ``rms_rel`` (RMS of the error / the row's natural scale: load, load·radius, radius)
    and ``n``; ``predictions`` of the test rows under the key ``"_pred"``."""
    pred = model(test, result.soil, result.options, result.sinkage_offset, gravity)
    out: dict[str, Any] = {"_pred": pred}
    for q in test.quantities:
        mq = np.isfinite(test.measured[q])
        if q not in train.measured or not np.isfinite(train.measured[q]).any():
            continue
        mean = float(np.nanmean(train.measured[q]))
        d = (pred[q] - test.measured[q])[mq]
        d = np.where(np.isfinite(d), d, np.nan)
        base = (mean - test.measured[q])[mq]
        rms = float(np.sqrt(np.nanmean(d ** 2)))
        brms = float(np.sqrt(np.mean(base ** 2)))
        out[q] = {"n": int(mq.sum()), "rms": rms, "baseline_rms": brms,
                  "ratio": rms / brms if brms > 0 else math.inf,
                  "rms_rel": float(np.sqrt(np.nanmean((d / test.norm(q)[mq]) ** 2))),
                  "baseline_rel": float(np.sqrt(np.mean((base / test.norm(q)[mq]) ** 2))),
                  "n_unfit": int(np.count_nonzero(np.isnan(d)))}
    return out


# --------------------------------------------------------------------------------- output
def _fmt(v: float) -> str:
    return f"{v:.6g}"


def summary_text(result: FitResult, cond: Conditions, held: Mapping[str, Any] | None = None,
                 per_point: bool = True) -> str:
    """The human-readable report ``rover-sim fit`` prints (and writes into the TOML's comments)."""
    L = [f"fit of {len(result.specs)} parameters to {result.n_rows} rows ({result.n_residuals} values) "
         f"of {cond.file}: {'converged' if result.success else 'NOT converged'} ({result.message}); "
         f"{result.nfev} evaluations, {result.seconds:.1f} s",
         f"residuals e = (predicted - measured) / sigma, sigma = "
         + ("the row's _std where given, else " if result.weights == "std" else "")
         + "scale x (load for forces, load x radius for torque, radius for sinkage); "
         + "scales " + (", ".join(f"{q}={v:g}" for q, v in result.scales.items()) or "all 1")
         + f"; s^2 = {result.s2:.4g}",
         "", f"{'parameter':<16}{'start':>13}{'fitted':>13}{'sigma':>12}  {'unit':<11}{'bounds':<24}flag"]
    for s in result.specs:
        flag = f"AT {result.at_bound[s.name].upper()} BOUND" if s.name in result.at_bound else ""
        L.append(f"{s.name:<16}{_fmt(result.start[s.name]):>13}{_fmt(result.values[s.name]):>13}"
                 f"{_fmt(result.sigma[s.name]):>12}  {s.unit:<11}{f'[{s.lo:g}, {s.hi:g}]':<24}{flag}")
    L += [f"warning: {w}" for w in result.warnings]
    if result.n_unfit:
        L.append(f"warning: {result.n_unfit} predictions failed (load not carried within z <= r); "
                 f"counted as e = {UNFIT_RESIDUAL:g}")
    L += ["", "training rows, RMS(predicted - measured): " + ", ".join(
        f"{q} {_fmt(v)}" for q, v in result.rms.items())]
    if held:
        L += ["", f"held-out rows: {'quantity':<18}{'n':>4}{'RMS':>12}{'baseline':>12}{'ratio':>8}"
                  f"{'RMS/scale':>11}"]
        for q in QUANTITIES:
            if q in held:
                h = held[q]
                L.append(f"               {q:<18}{h['n']:>4}{_fmt(h['rms']):>12}{_fmt(h['baseline_rms']):>12}"
                         f"{h['ratio']:>8.3f}{h['rms_rel']:>11.4f}")
        L.append("  (baseline: every held-out row predicted by the training rows' mean; "
                 "RMS/scale: error / load, load x radius or radius)")
    if per_point:
        qs = list(result.residuals)
        L += ["", "per point (training): id, then measured / predicted / e for " + ", ".join(qs)]
        for i, rid in enumerate(cond.ids):
            cells = []
            for q in qs:
                m = cond.measured[q][i]
                if np.isfinite(m):
                    cells.append(f"{_fmt(m)} / {_fmt(result.predictions[q][i])} / "
                                 f"{result.residuals[q][i]:+.3f}")
                else:
                    cells.append("-")
            L.append(f"  {rid}: " + "; ".join(cells))
    return "\n".join(L)


def fitted_toml(result: FitResult, cond: Conditions, command: str,
                held: Mapping[str, Any] | None = None, date: str | None = None) -> str:
    """The fitted soil as a soil file (:func:`contact_laws.soil.soil_to_toml`) with its provenance
    in comment lines (data file sha256, date, command, parameters ± σ, residuals per point) and a
    ``notes`` line; :func:`contact_laws.soil.load_soil_file` reads it back to the fitted soil."""
    from contact_laws.soil import soil_to_toml

    date = date or _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    fitted = ", ".join(f"{s.name} = {_fmt(result.values[s.name])} ± {_fmt(result.sigma[s.name])} {s.unit}"
                       for s in result.specs)
    soil = dataclasses.replace(
        result.soil, name=f"fit_{result.soil.name}"[:80] if not result.soil.name.startswith("fit_")
        else result.soil.name,
        source=f"rover-sim fit to {cond.file} (sha256 {cond.sha256}) on {date}",
        notes=(f"fitted {fitted}; the other values from the start soil {result.soil.name!r}. "
               f"{result.n_rows} rows, s^2 = {result.s2:.4g}"
               + (f"; at a bound: {', '.join(result.at_bound)}" if result.at_bound else "")
               + (f"; sinkage datum offset {result.sinkage_offset:.6g} m (not a soil value)"
                  if any(s.name == "sinkage_offset" for s in result.specs) else "")))
    head = ["# soil fitted by rover-sim fit (rover_sim.fit)", f"# date: {date}",
            f"# command: {command}", f"# data: {cond.file}", f"# data sha256: {cond.sha256}", "#"]
    head += ["# " + line for line in summary_text(result, cond, held).splitlines()]
    return "\n".join(head) + "\n\n" + soil_to_toml(soil)


def plot_fit(path: str, result: FitResult, cond: Conditions, test: Conditions | None = None,
             test_pred: Mapping[str, np.ndarray] | None = None, title: str = "") -> None:
    """Measured against predicted, one panel per quantity, training and held-out rows marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .trace import atomic_write

    qs = list(result.residuals)
    fig, axes = plt.subplots(1, len(qs), figsize=(4.2 * len(qs), 4.0), constrained_layout=True,
                             squeeze=False)
    units = {"drawbar_pull_N": ("drawbar pull", "N", 1.0), "sinkage_m": ("sinkage", "mm", 1e3),
             "torque_Nm": ("torque", "N·m", 1.0), "lateral_force_N": ("lateral force", "N", 1.0)}
    for ax, q in zip(axes[0], qs):
        label, unit, k = units[q]
        sets = [("fit rows", cond, result.predictions, "o")]
        if test is not None and test_pred is not None and q in test.measured:
            sets.append(("held-out rows", test, test_pred, "s"))
        lo, hi = math.inf, -math.inf
        for name, c, p, mk in sets:
            m = np.isfinite(c.measured[q])
            x, y = c.measured[q][m] * k, p[q][m] * k
            ax.plot(x, y, mk, ms=4, label=name, alpha=0.8)
            fin = np.concatenate([x, y[np.isfinite(y)]])
            if fin.size:
                lo, hi = min(lo, fin.min()), max(hi, fin.max())
        if math.isfinite(lo):
            ax.plot([lo, hi], [lo, hi], "k-", lw=0.8, label="1:1")
        ax.set_xlabel(f"measured {label} [{unit}]")
        ax.set_ylabel(f"predicted {label} [{unit}]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), suffix=".png")
    plt.close(fig)
