"""The contact-law interface: what a law receives per step and what it returns.

A contact law turns the wheel-contact state of one step into the wheel wrenches ``lam_w`` of

    M(q) v̇ + c(q, v) = f + Aᵀ λ + A_wᵀ λ_w,        A_w v = u_c                (seed 001, eq. 1–3)

integrated by the semi-implicit step of DESIGN §4:

    M̃ v_{k+1} = M̃ v_k + h (f − c + A_wᵀ λ_w) + h Âᵀ λ̂,     M̃ = M − h A_wᵀ G A_w,   G = ∂λ_w/∂u_c

Like Drake's contact-solver boundary, a law sees only arrays: the step size ``h``, per-wheel
geometry (radius, width, sinkage), the contact velocities ``u_c`` and, on request, the dynamics
operator of the step (the Delassus matrix ``W = A_w K⁻¹ A_wᵀ`` and the free contact velocity
``u_free``).  It never sees the rover, Pinocchio, or the integrator.  This package imports NumPy and
SciPy only.

Per wheel, everything lives in the contact frame C = (t, l, n) of DESIGN §3:
``u_c[i] = [v_t, v_l, v_n, ω_t, ω_l, ω_n]`` is the spatial velocity of the wheel body at C (the
material point of the rim), and ``lam_w[i] = [F_t, F_l, F_n, M_t, M_l, M_n]`` the wrench the soil
applies to the wheel at C.  ``n`` points out of the ground, so ``v_n < 0`` means sinking and
``F_n > 0`` means the soil pushes the wheel up.  A force ``F_t`` at C produces the moment
``−r F_t`` about the axle ``l``; a soil law whose resistive torque is ``T`` (the torque the motor
must supply at steady state) therefore puts ``M_l = r F_t − T`` so that the axle feels exactly
``−T``.  The integrator reports ``torque = r F_t − M_l`` for every law.

How to add a contact law
------------------------
1.  Write a frozen dataclass that subclasses :class:`ContactLaw`.  Its fields are its parameters,
    each with a default, an SI unit and a one-line doc in ``field(metadata={"unit": ..., "doc": ...})``
    (``rover-sim laws`` prints them).  Validate in ``__post_init__`` and raise
    :class:`ParameterError` naming the field and the allowed range.
2.  If the law needs soil parameters, give it a ``soil: Soil`` field; :meth:`ContactLaw.create`
    fills it from the scenario's soil.  Do not read files or globals.
3.  Implement :meth:`ContactLaw.initial_state` (``None`` for a memoryless law) and
    :meth:`ContactLaw.evaluate`, which returns a :class:`LawOutput`:
    ``lam_w`` (nw, 6) always; ``G = ∂lam_w/∂u_c`` (nw, 6, 6) where the law can give it (it lets
    stiff laws run at millisecond steps); ``rows`` for a constraint law (ideal rolling).
    If the law needs the step's dynamics (stiction solved at the velocity level), set the class
    attribute ``needs_dynamics = True`` and read ``problem.dyn``; ask ``dyn.delassus(rows)`` for
    only the wrench components the law uses (``(0, 1, 2)``: forces) — the integrator then
    computes only those rows.
4.  If the law has state, implement :meth:`ContactLaw.advance`, which receives the contact
    velocity ``u_next`` and the wrench actually applied over the step and returns the new state.
    Never mutate the ``problem``, the old state or any input array: return new arrays.  Nor keep
    a ``problem`` array in the state as it is: the integrator refills the same arrays (its
    contact workspace) every step, so they hold for ``evaluate`` and ``advance`` of one step only
    (copy what must last longer).
    Optional: a method ``steady_state(r, b, W, slips, gravity=9.81)`` returning a mapping of
    columns (``slip, sinkage_m, drawbar_pull_N, torque_Nm, normal_load_N``, optional
    ``converged``) is the law's single-wheel steady-state solver; ``rover-sim wheel`` uses it
    instead of the dynamic test bed (``bekker`` has one).
5.  Fill ``LawOutput.torque`` only if it differs from ``r F_t − M_l`` (it should not); diagnostics
    (sinkage, slip, slip angle, forces, torque) are computed uniformly by the integrator so laws
    compare column by column.
6.  Register it: ``@register("my_law")`` in this package, or for a third-party package an entry
    point in the group ``rover_sim.contact_laws`` (``my_law = my_pkg.module:MyLaw``).
7.  Add it to nothing else: the contract tests in ``tests/test_law_contract.py`` run over every
    registered law (shapes, finiteness, no mutation, unilateral normal force, friction cone,
    dissipation).  Add a physics test with a closed form or an independent computation.
8.  Speed (optional): a built-in law is one kernel, not a NumPy version and a compiled twin.
    Write the per-wheel arithmetic as loop kernels decorated with :func:`contact_laws._jit.njit`
    (with ``ROVER_SIM_JIT=0`` they run interpreted: keep them valid plain Python), and have
    ``evaluate`` / ``advance`` call them.  Then give the law a :meth:`ContactLaw.kernel`
    returning a :class:`LawKernel`: two kernels with the uniform signatures documented there
    (the step passes the contact's own buffers: ``sc`` rows in :data:`SCALARS` order), the
    parameters as one float array (:func:`as_floats`; counts as ints via :func:`check_int`: an
    int parameter would compile a second version), tables as one 2-D float array, and the state
    packed in one float array (:meth:`ContactLaw.pack_state` / :meth:`ContactLaw.unpack_state`).
    Add its line ``step_<law>, step_<law>_box = _pair(...)`` to ``rover_sim/step.py``
    (``FUSED``; the ``_box`` step serves models without body-contact points): the simulator
    then runs the whole step after Pinocchio in one compiled call.
    ``tests/test_step.py`` checks that fused step against the generic path and against a dense
    KKT solve; the law's own oracle (``tests/test_<law>_oracle.py``) checks the kernel against
    the equations, never against a second implementation.  Numerical constants (regularisations,
    difference steps) go in :mod:`contact_laws.numerics`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any, Callable, ClassVar, Mapping, NamedTuple, Protocol

import numpy as np

from ._jit import njit

ENTRY_POINT_GROUP = "rover_sim.contact_laws"


class ParameterError(ValueError):
    """An invalid parameter; ``field`` names it (``k_phi``, ``mu`` ...)."""

    def __init__(self, field_name: str, message: str):
        super().__init__(f"{field_name}: {message}")
        self.field = field_name


class DynamicsOperator(Protocol):
    """The step's dynamics as the contact sees it (computed lazily by the integrator).

    ``u_next = u_free + h · W @ lam_w.ravel()`` holds exactly for an explicit wrench ``lam_w``
    (nw, 6) applied over the step, with the joint constraints of the rover enforced.
    """

    def delassus(self, rows: tuple[int, ...] | None = None) -> np.ndarray:
        """(6 nw, 6 nw), symmetric positive semi-definite.  ``rows``: the components of each
        wheel's wrench a law uses (``(0, 1, 2)``: the forces); then (k nw, k nw) with
        ``W_k[k i + a, k j + b] = W[6 i + rows[a], 6 j + rows[b]]`` — the integrator computes only
        those rows, so a law that needs fewer than six pays less."""
        ...

    def u_free(self) -> np.ndarray:  # (nw, 6): contact velocity at the end of the step with lam_w = 0
        ...


def wrench_rows(nw: int, rows: tuple[int, ...] | None) -> np.ndarray:
    """Indices, among the 6 nw rows of A_w, of the components ``rows`` of every wheel's wrench."""
    if rows is None:
        return np.arange(6 * nw, dtype=np.int64)
    comp = np.asarray(rows, dtype=np.int64)
    if comp.ndim != 1 or comp.size == 0 or comp.min() < 0 or comp.max() > 5:
        raise ValueError(f"delassus: rows must be components 0..5 of a wheel's wrench, got {rows}")
    return (6 * np.arange(nw, dtype=np.int64)[:, None] + comp[None, :]).ravel()


def delassus_rows(W: np.ndarray, rows: tuple[int, ...] | None) -> np.ndarray:
    """``DynamicsOperator.delassus(rows)`` from the full (6 nw, 6 nw) operator ``W`` (for operators
    that hold the full one: test doubles, the NumPy integrator path)."""
    if rows is None:
        return W
    sel = wrench_rows(W.shape[0] // 6, rows)
    return W[np.ix_(sel, sel)]


@dataclass(frozen=True)
class ContactProblem:
    """Everything a law may use in one step; all arrays are per wheel (leading axis nw).

    The arrays are valid for this step's ``evaluate`` and ``advance``: the next step overwrites
    them (checklist item 4)."""

    h: float                  # s, step size
    t: float                  # s, time at the start of the step
    r: np.ndarray             # m, wheel radius
    b: np.ndarray             # m, wheel width
    z: np.ndarray             # m, sinkage of the lowest rim point below the surface, ≥ 0
    in_contact: np.ndarray    # bool
    u_c: np.ndarray           # (nw, 6) [v_t, v_l, v_n, ω_t, ω_l, ω_n] of the rim point C, in C
    omega: np.ndarray         # rad/s, wheel spin about its axle (ω_l)
    v_x: np.ndarray           # m/s, forward speed of the wheel centre along t
    v_y: np.ndarray           # m/s, lateral speed of the wheel centre along l
    v_z: np.ndarray           # m/s, speed of the wheel centre along n (negative when sinking)
    slip: np.ndarray          # Wong's slip ratio, regularised at standstill (contact_laws.kinematics)
    slip_angle: np.ndarray    # rad, atan2(v_l, |v_t|)
    gravity: float = 9.81     # m/s², magnitude
    dyn: DynamicsOperator | None = None
    depth: np.ndarray | None = None  # m, signed penetration (z = max(depth, 0)); < 0 is clearance
    z_r: np.ndarray | None = None    # m, rut depth ahead below the undisturbed surface (None: 0)
    z_u: np.ndarray | None = None    # m, deepest earlier loading there (None: 0, virgin soil)

    @property
    def nw(self) -> int:
        return int(self.z.shape[0])


@dataclass(frozen=True)
class ConstraintRows:
    """Rows of ``A_w`` a constraint law enforces: ``u_c[mask] → target`` at the end of the step.

    ``unilateral`` rows may only push (multiplier ≥ 0 along +n); when a unilateral row of a wheel
    would pull, the integrator releases every row of that wheel (the wheel lifts off).
    """

    mask: np.ndarray          # (nw, 6) bool
    target: np.ndarray        # (nw, 6) target contact velocity (Baumgarte terms included)
    unilateral: np.ndarray    # (nw, 6) bool


@dataclass(frozen=True)
class LawOutput:
    lam_w: np.ndarray                     # (nw, 6) wrench on the wheel at C, in C
    G: np.ndarray | None = None           # (nw, 6, 6) ∂lam_w/∂u_c (per wheel block)
    rows: ConstraintRows | None = None
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)  # law-specific per-wheel channels


# ------------------------------------------------------------------------------ law kernels
# The per-wheel scalars a kernel receives, rows of ``sc`` (8, nw): the order of the contact's
# buffer (rover_sim.contact), so the step passes a view, not a copy.
# z_r, z_u: the terrain's history under the wheel (rover_sim.deformable; 0 on a rigid terrain): the
# depth of the surface ahead below the undisturbed surface, and the deepest earlier loading there
SCALARS = ("depth", "z", "omega", "v_x", "v_y", "v_z", "slip", "slip_angle", "z_r", "z_u")
SC_DEPTH, SC_Z, SC_OMEGA, SC_VX, SC_VY, SC_VZ, SC_SLIP, SC_SLIP_ANGLE, SC_ZR, SC_ZU = range(10)
N_SCALARS = len(SCALARS)
# what the step does around a law kernel
MODE_EXPLICIT = 0   # the kernel fills lam (nw, 6) and G (nw, 6, 6)
MODE_ROWS = 1       # the kernel fills mask, target, unilateral (nw, 6): constraint rows
MODE_DYNAMICS = 2   # as explicit (G ignored: zero), given the step's Delassus W and u_free


class LawKernel(NamedTuple):
    """A built-in law's compiled kernels and constants (checklist item 8).

    ``evaluate(h, g, prm, tab, r, b, sc, inc, u_c, W, u_free, st, st_next, lam, G, mask, target,
    uni)`` returns 0 or an error status, and writes its outputs (every entry of them: the step
    does not clear them); it may leave a provisional new state in ``st_next`` (what it predicted),
    which ``advance(h, prm, tab, r, b, sc, inc, u_c, u_next, lam_applied, st, st_next)`` then
    completes from the velocities and wrench actually applied.  ``st``: the law's state packed in one float64 array
    (``n_state`` entries; :meth:`ContactLaw.pack_state`).  ``rows``: for ``MODE_DYNAMICS``, the
    wrench components whose Delassus block the law reads (``W`` is then (k nw, k nw))."""

    evaluate: Callable
    advance: Callable
    mode: int
    prm: np.ndarray          # float64 (k,): the law's scalar parameters
    tab: np.ndarray          # float64 (m, p): its tables (quadrature rules ...), (1, 1) if none
    n_state: int = 0
    rows: tuple[int, ...] | None = None


@njit
def no_state_advance(h, prm, tab, r, b, sc, inc, u_c, u_next, lam_applied, st, st_next):
    """``LawKernel.advance`` of a law without state."""
    return 0


def scalars(problem: "ContactProblem") -> np.ndarray:
    """The ``sc`` rows of a kernel (SCALARS order) from a :class:`ContactProblem`, for a law's
    Python ``evaluate``; every per-wheel array must have nw entries (a kernel reads without
    bounds checks)."""
    nw = problem.nw
    sc = np.empty((len(SCALARS), nw))
    for k, name in enumerate(SCALARS):
        x = getattr(problem, name)
        if x is None and name == "depth":
            x = problem.z
        elif x is None and name in ("z_r", "z_u"):
            x = np.zeros(nw)
        x = np.asarray(x, dtype=float)
        if x.shape != (nw,):
            raise ValueError(f"ContactProblem.{name}: shape {x.shape}, expected ({nw},)")
        sc[k] = x
    if np.shape(problem.in_contact) != (nw,) or np.shape(problem.u_c) != (nw, 6):
        raise ValueError(f"ContactProblem: in_contact must be ({nw},) and u_c ({nw}, 6)")
    return sc


@dataclass(frozen=True)
class ContactLaw:
    """Base class of every law; see the module docstring for the checklist."""

    name: ClassVar[str] = ""
    needs_dynamics: ClassVar[bool] = False
    uses_soil: ClassVar[bool] = False
    dissipative: ClassVar[bool] = True      # tangential force never adds energy
    unilateral: ClassVar[bool] = True       # normal force never pulls

    def initial_state(self, nw: int) -> Any:
        return None

    def evaluate(self, problem: ContactProblem, state: Any) -> LawOutput:  # pragma: no cover
        raise NotImplementedError

    def advance(self, problem: ContactProblem, state: Any, u_next: np.ndarray,
                lam_applied: np.ndarray) -> Any:
        return state

    def kernel(self) -> LawKernel | None:
        """The law's compiled kernels (checklist item 8), or None: the simulator then calls
        :meth:`evaluate` and :meth:`advance` (the generic path, e.g. a plain-NumPy plug-in)."""
        return None

    def pack_state(self, state: Any, nw: int) -> np.ndarray:
        """The state as the kernel's float64 array (laws with a kernel and a state)."""
        return np.zeros(0)

    def unpack_state(self, st: np.ndarray, nw: int) -> Any:
        """The inverse of :meth:`pack_state`."""
        return None

    # Optional hook (checklist item 4): a law with a single-wheel steady-state solver defines
    # ``steady_state(r, b, W, slips, gravity=9.81) -> Mapping`` of the steady-state columns.
    steady_state: ClassVar[Callable | None] = None

    @classmethod
    def create(cls, params: Mapping[str, Any] | None = None, soil: Any = None) -> "ContactLaw":
        """Build the law from a parameter table (unknown names are an error) and a soil."""
        params = dict(params or {})
        names = {f.name for f in dataclasses.fields(cls)}
        for key in params:
            if key not in names or key == "soil":
                raise ParameterError(key, f"unknown parameter of law '{cls.name}' "
                                          f"(known: {', '.join(sorted(names - {'soil'})) or 'none'})")
        if "soil" in names:
            if soil is None:
                raise ParameterError("soil", f"law '{cls.name}' needs a soil")
            params["soil"] = soil
        try:
            return cls(**params)
        except TypeError as exc:  # wrong type reaching a comparison in __post_init__
            raise ParameterError("params", str(exc)) from None

    @classmethod
    def parameters(cls) -> list[dict[str, Any]]:
        """Name, default, unit and doc of each parameter (for ``rover-sim laws``)."""
        out = []
        for f in dataclasses.fields(cls):
            if f.name == "soil":
                continue
            default = f.default if f.default is not dataclasses.MISSING else None
            out.append({"name": f.name, "default": default,
                        "unit": f.metadata.get("unit", ""), "doc": f.metadata.get("doc", "")})
        return out


def param(default: Any, unit: str = "", doc: str = "") -> Any:
    """A law parameter with its unit and doc (dataclass field)."""
    return field(default=default, metadata={"unit": unit, "doc": doc})


def check_range(name: str, value: Any, lo: float | None = None, hi: float | None = None,
                lo_open: bool = False, hi_open: bool = False) -> None:
    """Raise :class:`ParameterError` naming ``name`` unless ``value`` is a finite number in range."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(name, f"must be a number, got {type(value).__name__} {value!r}")
    if not np.isfinite(value):
        raise ParameterError(name, f"must be finite, got {value!r}")
    bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
    bad_hi = hi is not None and (value >= hi if hi_open else value > hi)
    if bad_lo or bad_hi:
        lb = "-inf" if lo is None else f"{lo:g}"
        ub = "inf" if hi is None else f"{hi:g}"
        rng = ("(" if lo_open or lo is None else "[") + f"{lb}, {ub}" + (")" if hi_open or hi is None else "]")
        raise ParameterError(name, f"must be in {rng}, got {value!r}")


def check_int(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    """Raise :class:`ParameterError` naming ``name`` unless ``value`` is an integer in
    [lo, hi]; returns it as a Python ``int`` (``2.0`` or ``True`` is refused: a float count
    would run in a compiled kernel and raise in NumPy's ``range``)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo or \
            (hi is not None and value > hi):
        rng = f"[{lo}, {hi}]" if hi is not None else f"≥ {lo}"
        raise ParameterError(name, f"must be an integer {'in ' if hi is not None else ''}{rng}, "
                                   f"got {value!r}")
    return int(value)


def as_floats(law: Any, names) -> None:
    """Store the named (validated) parameters of a frozen law as Python floats: an integer from
    a scenario file (``k_n = 100000``) would otherwise make Numba compile a second version of
    the kernel (checklist item 8)."""
    for name in names:
        object.__setattr__(law, name, float(getattr(law, name)))


# ----------------------------------------------------------------------------------- registry
_REGISTRY: dict[str, type[ContactLaw]] = {}
_ENTRY_POINTS_LOADED = False


def register(name: str):
    """Class decorator: register a law under ``name``."""

    def deco(cls: type[ContactLaw]) -> type[ContactLaw]:
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def _load_entry_points() -> None:
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _REGISTRY:
            continue
        cls = ep.load()
        cls.name = ep.name
        _REGISTRY[ep.name] = cls


def available_laws() -> list[str]:
    _load_entry_points()
    return sorted(_REGISTRY)


def get_law(name: str) -> type[ContactLaw]:
    _load_entry_points()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ParameterError("law", f"unknown contact law '{name}' (available: "
                                    f"{', '.join(available_laws())})") from None


def make_law(name: str, params: Mapping[str, Any] | None = None, soil: Any = None) -> ContactLaw:
    return get_law(name).create(params, soil)
