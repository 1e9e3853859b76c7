"""Contract tests over every registered contact law, third-party plug-ins included.

Random valid per-wheel inputs (hypothesis) must give: the right shapes, finite outputs, inputs and
state left untouched, a normal force that never pulls (unilateral laws), friction inside its cone
(Coulomb), and a tangential wrench that never adds energy (dissipative laws):

    P_T = F_t v_t + F_l v_l + M_l ω_l ≤ 0        (power of the soil's tangential wrench at C)
"""
from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from contact_laws import available_laws, get_law, make_law
from contact_laws.base import ContactProblem, ParameterError, delassus_rows
from contact_laws.kinematics import slip_angle, slip_ratio

TOL = {
    "power_W": 1e-6,        # W, dissipation slack
    "cone_rel": 1e-9,       # ‖F_T‖ ≤ μ F_n (1 + tol)
    "fn_N": 0.0,            # F_n ≥ −tol
}

PLUGIN = "demo_drag"


def _soil():
    try:
        from contact_laws.soil import get_soil
    except ImportError:  # pragma: no cover
        return None
    return get_soil("dry_sand")


def law_instance(name):
    cls = get_law(name)
    return make_law(name, {}, _soil() if cls.uses_soil else None)


class FakeDynamics:
    """A Delassus operator of a made-up rover: W = J M⁻¹ Jᵀ from random SPD M and J."""

    def __init__(self, rng, nw, u_c):
        nv = 6 * nw + 4
        B = rng.normal(size=(nv, nv))
        M_inv = np.linalg.inv(B @ B.T / nv + np.eye(nv) * 5.0)
        J = rng.normal(size=(6 * nw, nv))
        self._W = J @ M_inv @ J.T
        self._u = u_c.copy()

    def delassus(self, rows=None):
        return delassus_rows(self._W, rows)

    def u_free(self):
        return self._u


@st.composite
def problems(draw):
    nw = draw(st.integers(1, 6))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.08, 0.4, nw)
    b = rng.uniform(0.05, 0.3, nw)
    z = rng.uniform(0.0, 0.2, nw) * r * draw(st.sampled_from([0.0, 0.3, 1.0]))
    depth = np.where(rng.random(nw) < 0.2, -rng.uniform(0, 0.05, nw), z)
    z = np.maximum(depth, 0.0)
    u_c = rng.normal(0.0, 0.5, (nw, 6)) * draw(st.sampled_from([0.0, 1e-4, 1.0]))
    omega = u_c[:, 4]
    v_x = u_c[:, 0] + r * omega
    v_y = u_c[:, 1]
    v_z = u_c[:, 2]
    h = draw(st.sampled_from([2.5e-4, 1e-3, 2e-3]))
    p = ContactProblem(h=h, t=0.0, r=r, b=b, z=z, in_contact=depth > 0, u_c=u_c, omega=omega,
                       v_x=v_x, v_y=v_y, v_z=v_z, slip=slip_ratio(v_x, r * omega),
                       slip_angle=slip_angle(v_x, v_y), depth=depth)
    return p, rng


def _snapshot(p):
    return {k: copy.deepcopy(getattr(p, k)) for k in p.__dataclass_fields__ if k != "dyn"}


def _same(a, b):
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b, equal_nan=True)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if hasattr(a, "__dataclass_fields__"):
        return all(_same(getattr(a, k), getattr(b, k)) for k in a.__dataclass_fields__)
    return a == b


def test_plugin_law_is_registered_through_entry_points():
    assert PLUGIN in available_laws(), (
        "the demo plug-in is not installed: pip install ./tests/plugin_law (the README's test "
        "command does it)")
    law = make_law(PLUGIN, {"k": 1e4})
    assert law.k == 1e4


def test_unknown_law_lists_available():
    with pytest.raises(ParameterError, match="available: .*coulomb") as exc:
        make_law("nope")
    assert exc.value.field == "law"


@pytest.mark.parametrize("name", available_laws())
def test_unknown_parameter_is_named(name):
    cls = get_law(name)
    with pytest.raises(ParameterError) as exc:
        cls.create({"not_a_param": 1.0}, _soil() if cls.uses_soil else None)
    assert exc.value.field == "not_a_param"


COUNTS = [("coulomb", "max_iter", 1, None), ("bekker", "n_quad", 2, 512),
          ("elastoplastic", "n_soil", 8, 4096), ("elastoplastic", "n_rim", 8, 4096)]


@pytest.mark.parametrize("name, field, lo, hi", COUNTS)
def test_count_parameters_take_integers_only(name, field, lo, hi):
    """A float or bool count is refused by name (the compiled kernels would take 30.0 where
    NumPy's range raises); a NumPy integer is stored as a Python int."""
    cls = get_law(name)
    soil = _soil() if cls.uses_soil else None
    for bad in (float(lo + 1), True, lo - 1, *(() if hi is None else (hi + 1,)), "8"):
        with pytest.raises(ParameterError, match="must be an integer") as exc:
            cls.create({field: bad}, soil)
        assert exc.value.field == field, bad
    law = cls.create({field: np.int64(lo + 1)}, soil)
    assert type(getattr(law, field)) is int and getattr(law, field) == lo + 1


@pytest.mark.parametrize("name", available_laws())
def test_parameters_are_documented(name):
    for p in get_law(name).parameters():
        assert p["doc"], f"{name}.{p['name']} has no doc"


@pytest.mark.parametrize("name", available_laws())
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=problems())
def test_contract(name, data):
    problem, rng = data
    law = law_instance(name)
    if law.needs_dynamics:
        import dataclasses

        problem = dataclasses.replace(problem, dyn=FakeDynamics(rng, problem.nw, problem.u_c))
    nw = problem.nw
    state = law.initial_state(nw)
    before, state_before = _snapshot(problem), copy.deepcopy(state)
    out = law.evaluate(problem, state)
    assert _same(before, _snapshot(problem)), "evaluate mutated its inputs"
    assert _same(state_before, state), "evaluate mutated the state"
    lam = out.lam_w
    assert lam.shape == (nw, 6) and np.all(np.isfinite(lam))
    if out.G is not None:
        assert out.G.shape == (nw, 6, 6) and np.all(np.isfinite(out.G))
    if out.rows is not None:
        for a in (out.rows.mask, out.rows.target, out.rows.unilateral):
            assert a.shape == (nw, 6)
        assert np.all(np.isfinite(out.rows.target))
    off = ~problem.in_contact
    if out.rows is None:
        assert np.all(lam[off] == 0.0), "force on a wheel that is off the ground"
    if law.unilateral:
        assert np.all(lam[:, 2] >= -TOL["fn_N"])
    if name == "coulomb":
        F_T = np.linalg.norm(lam[:, :2], axis=1)
        assert np.all(F_T <= law.mu * lam[:, 2] * (1 + TOL["cone_rel"]) + 1e-12)
    if law.dissipative and out.rows is None:
        if law.needs_dynamics:  # the law's forces act at the end-of-step velocity
            u = problem.dyn.u_free() + problem.h * (problem.dyn.delassus() @ lam.ravel()).reshape(nw, 6)
        else:
            u = problem.u_c
        P_T = lam[:, 0] * u[:, 0] + lam[:, 1] * u[:, 1] + lam[:, 4] * u[:, 4]
        assert np.all(P_T <= TOL["power_W"] * (1 + np.abs(lam).max())), P_T
    u_next = problem.u_c + rng.normal(0, 0.01, problem.u_c.shape)
    lam_applied = lam.copy()
    new_state = law.advance(problem, state, u_next, lam_applied)
    assert _same(before, _snapshot(problem)), "advance mutated its inputs"
    assert _same(state_before, state), "advance mutated the old state"
    if new_state is not None:
        leaves = new_state if isinstance(new_state, (tuple, list)) else [new_state]
        if isinstance(new_state, dict):
            leaves = list(new_state.values())
        for leaf in leaves:
            if isinstance(leaf, np.ndarray) and leaf.dtype.kind == "f":
                assert np.all(np.isfinite(leaf))
