"""One table of the numerical constants of the step (as MuJoCo Warp's ``types.py`` keeps them).

Every regularisation, tolerance and finite-difference step that the kernels of ``rover_sim`` and
``contact_laws`` use is named here once, with its unit and the reason for its size.  Kernels
read the module-level names below (Numba freezes a global float into the machine code); the
table :data:`NUMERICS` lists them with their documentation (``rover-sim schema`` and the README
print it).  Change a value here and every kernel that uses it follows (after Numba recompiles:
its cache is keyed on the source file, so touch or clear ``__pycache__``).

Physical parameters (stiffnesses, friction, Baumgarte's α, the divergence limit ``v_max``) are
not here: they belong to the scenario or the law and are validated there.
"""
from __future__ import annotations

from typing import NamedTuple


class Constant(NamedTuple):
    name: str
    value: float
    unit: str
    why: str


NUMERICS: tuple[Constant, ...] = (
    Constant("SLIP_EPS", 1e-3, "m/s",
             "speed that regularises Wong's slip ratio and the slip angle at standstill: "
             "s = (rω − v) D / (D² + ε²), β = atan2(v_l, sqrt(v_t² + ε²)); continuous at rest, "
             "exact (to 1e-6 relative) above 1 m/s"),
    Constant("KKT_EPS_REL", 1e-10, "-",
             "regularisation of the Schur complement S = Â M̃⁻¹ Âᵀ + ε I, relative to the mean of "
             "|diag S|: makes redundant rows (six rolling wheels on one rigid chassis) solvable "
             "without moving a consistent answer by more than ~1e-10"),
    Constant("KKT_EPS_FLOOR", 1e-12, "(unit of S)",
             "lower bound of the mean |diag S| in that regularisation (an all-zero S stays "
             "solvable)"),
    Constant("AXLE_NORMAL_TOL", 1e-9, "-",
             "‖axle × n‖ below this: the axle lies along the terrain normal (a wheel on its side) "
             "and has no rolling direction; t falls back to e_x"),
    Constant("Q_MATCH_TOL", 1e-9, "-",
             "WheelContact.compute's check that q is the configuration of the Pinocchio data: "
             "largest wheel-joint Jacobian column difference / (1 + ‖p‖∞); round-off is ~1e-15"),
    Constant("FD_REL", 1e-6, "-",
             "relative forward-difference step of the Bekker kernel's ∂/∂z (plus FD_ABS) and its "
             "∂/∂s (absolute in s); ~sqrt of the quadrature's smoothness, G to ~1e-5"),
    Constant("FD_ABS", 1e-12, "m",
             "absolute part of the sinkage difference step (a wheel at z = 0)"),
    Constant("CONSTRAINT_RESIDUAL_REL", 1e-6, "-",
             "the KKT rank check: an active constraint row whose residual |â·v − b̂| after the "
             "solve exceeds this × (|b̂| + Σ|â_i v_i|) cannot hold with the others (contradictory "
             "rows); consistent redundant rows leave ~KKT_EPS_REL"),
    Constant("CONSTRAINT_RESIDUAL_ABS", 1e-9, "m/s, rad/s",
             "the absolute part of that test (a rover at rest: every term ~0)"),
    Constant("CONE_STICK_MARGIN", 1e-9, "-",
             "coulomb's advance: a wheel whose ‖F_T‖ is below μ F_n (1 − this) stuck (its anchor "
             "stretches); on the cone it slid (the anchor sits at the cone force)"),
    Constant("SLIP_DIR_MIN", 1e-14, "m/s",
             "coulomb: a tangential speed below this has no direction (the slip direction stays 0)"),
    Constant("CONE_EXIT_REL", 1e-12, "-",
             "coulomb's active set: a sticking wheel leaves the cone (and slides) when ‖F_T‖ > "
             "μ F_n (1 + this) + this N; also its relative test of a pushing normal force"),
)

_VALUES = {c.name: c.value for c in NUMERICS}
SLIP_EPS: float = _VALUES["SLIP_EPS"]
KKT_EPS_REL: float = _VALUES["KKT_EPS_REL"]
KKT_EPS_FLOOR: float = _VALUES["KKT_EPS_FLOOR"]
AXLE_NORMAL_TOL: float = _VALUES["AXLE_NORMAL_TOL"]
Q_MATCH_TOL: float = _VALUES["Q_MATCH_TOL"]
FD_REL: float = _VALUES["FD_REL"]
FD_ABS: float = _VALUES["FD_ABS"]
CONE_STICK_MARGIN: float = _VALUES["CONE_STICK_MARGIN"]
CONSTRAINT_RESIDUAL_REL: float = _VALUES["CONSTRAINT_RESIDUAL_REL"]
CONSTRAINT_RESIDUAL_ABS: float = _VALUES["CONSTRAINT_RESIDUAL_ABS"]
SLIP_DIR_MIN: float = _VALUES["SLIP_DIR_MIN"]
CONE_EXIT_REL: float = _VALUES["CONE_EXIT_REL"]


def table() -> str:
    """The table as text (name, value, unit, why)."""
    return "\n".join(f"{c.name:<16} {c.value:<8g} {c.unit:<12} {c.why}" for c in NUMERICS)
