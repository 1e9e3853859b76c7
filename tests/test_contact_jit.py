"""The compiled wheel–terrain contact kernel against its NumPy reference, and its forward kinematics
against Pinocchio.

``WheelContact.compute`` runs a Numba kernel when ``contact_laws._jit.ENABLED``
(``rover_sim.contact._fill``, with the wheel placements from ``rover_sim._fk`` when q is given);
``WheelContact._compute_numpy`` is the vectorised reference.  Every field of ``ContactState`` must
agree to round-off on random configurations of the three rovers and of a rover with every joint
type the kinematics handle, on every terrain kind, and on the edge cases: wheel clear of the ground,
standstill, skid, drive, large slip angle, axle along the normal (no rolling direction).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from contact_laws import _jit
from contact_laws.kinematics import slip_angle, slip_ratio
from rover_sim import contact as contact_mod
from rover_sim._fk import KinematicChain, UnsupportedJoint
from rover_sim.contact import ContactState, WheelContact
from rover_sim.model import load_rover

from .conftest import URDF
from .test_contact import terrains
from .test_dynamics import random_q

TOL = {
    "fk": 1e-12,          # m and rotation entries: compiled forward kinematics vs Pinocchio's oMi
    "field_rel": 1e-12,   # compiled vs NumPy, max |Δ| / (1 + max |field|) per field
}

needs_jit = pytest.mark.skipif(not _jit.ENABLED, reason="Numba disabled (ROVER_SIM_JIT=0)")

# every joint kind of rover_sim._fk: free flyer, revolute, prismatic and continuous joints about
# unaligned axes, a planar joint, rotated joint origins, and a wheel centre off its joint origin
ODD_URDF = """<robot name="odd">
  <link name="base"><inertial><mass value="2"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="arm"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="slider"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="plate"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="wheel_a"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.01 -0.02 0.03" rpy="-0.6435011087932844 0 0"/><geometry><cylinder radius="0.2" length="0.1"/></geometry></collision></link>
  <link name="wheel_b"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.15" length="0.1"/></geometry></collision></link>
  <joint name="arm_joint" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0.1 0.2 -0.1" rpy="0.1 -0.2 0.3"/><axis xyz="0.36 0.48 0.8"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="slide_joint" type="prismatic"><parent link="arm"/><child link="slider"/>
    <origin xyz="0.3 0 -0.2" rpy="0 0.4 0"/><axis xyz="0.6 0.8 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="wheel_a_joint" type="continuous"><parent link="slider"/><child link="wheel_a"/>
    <origin xyz="0 0.1 -0.1" rpy="0.2 0.1 -0.3"/><axis xyz="0 0.6 0.8"/></joint>
  <joint name="plate_joint" type="planar"><parent link="base"/><child link="plate"/>
    <origin xyz="-0.3 0 -0.1" rpy="0 0 0.5"/><axis xyz="0 0 1"/></joint>
  <joint name="wheel_b_joint" type="continuous"><parent link="plate"/><child link="wheel_b"/>
    <origin xyz="0 -0.1 -0.2" rpy="0 0 0"/><axis xyz="0 1 0"/></joint>
</robot>
"""

FIELDS = [f.name for f in dataclasses.fields(ContactState)]


@pytest.fixture(scope="module")
def rovers(tmp_path_factory):
    odd = tmp_path_factory.mktemp("urdf") / "odd.urdf"
    odd.write_text(ODD_URDF)
    return {**{name: load_rover(path) for name, path in URDF.items()}, "odd": load_rover(str(odd))}


def rover_q(model, rng):
    """random_q of test_dynamics, plus the planar joint's (x, y, cos θ, sin θ)."""
    q = random_q(model, rng)
    pm = model.pin_model
    for jid in range(1, pm.njoints):
        j = pm.joints[jid]
        if j.shortname() == "JointModelPlanar":
            a = rng.uniform(-math.pi, math.pi)
            q[j.idx_q:j.idx_q + 4] = [*rng.uniform(-0.5, 0.5, 2), math.cos(a), math.sin(a)]
    return q


def computed_state(model, data, rng, lower: float = 0.0):
    """A random (q, v) of ``model`` (the base lowered by up to ``lower`` m, so that wheels touch),
    with ``data.compute(q, v)`` done."""
    q, v = random_q(model, rng), rng.normal(size=model.nv)
    if lower:
        q[2] -= rng.uniform(0.0, lower)
    data.compute(q, v)
    return q, v


def assert_states_agree(cs: ContactState, ref: ContactState, what: str = "") -> float:
    """Same shapes and dtypes, and every field within TOL['field_rel']; returns the worst."""
    worst = 0.0
    for name in FIELDS:
        a, b = getattr(cs, name), getattr(ref, name)
        assert a.shape == b.shape and a.dtype == b.dtype, f"{what} {name}"
        if b.dtype == bool:
            assert np.array_equal(a, b), f"{what} {name}: {a} vs {b}"
            continue
        err = float(np.max(np.abs(a - b), initial=0.0)) / (1.0 + float(np.max(np.abs(b), initial=0.0)))
        assert err < TOL["field_rel"], f"{what} {name}: {err:.2e}"
        worst = max(worst, err)
    return worst


# ------------------------------------------------------------------------ forward kinematics
@needs_jit
@pytest.mark.parametrize("name", [*sorted(URDF), "odd"])
def test_fk_matches_pinocchio_oMi(rovers, name):
    model = rovers[name]
    pm = model.pin_model
    ids = list(range(1, pm.njoints))       # every joint, not only the wheels'
    chain = KinematicChain(pm, ids)
    d = pm.createData()
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = rover_q(model, rng)
        pin.forwardKinematics(pm, d, q)
        R, p = chain.placements(q)
        for k, jid in enumerate(ids):
            assert np.max(np.abs(R[k] - d.oMi[jid].rotation)) < TOL["fk"], pm.names[jid]
            assert np.max(np.abs(p[k] - d.oMi[jid].translation)) < TOL["fk"], pm.names[jid]


@needs_jit
def test_fk_follows_pinocchio_on_unnormalised_joint_coordinates(rovers):
    """Pinocchio does not normalise the free flyer's quaternion nor (cos θ, sin θ); neither do we."""
    model = rovers["odd"]
    pm = model.pin_model
    ids = list(range(1, pm.njoints))
    chain = KinematicChain(pm, ids)
    d = pm.createData()
    q = rover_q(model, np.random.default_rng(8))
    q[3:7] *= 1.1
    for jid in ids:
        j = pm.joints[jid]
        if j.nq == 2:
            q[j.idx_q:j.idx_q + 2] *= 0.9
    pin.forwardKinematics(pm, d, q)
    R, p = chain.placements(q)
    for k, jid in enumerate(ids):
        assert np.max(np.abs(R[k] - d.oMi[jid].rotation)) < TOL["fk"]
        assert np.max(np.abs(p[k] - d.oMi[jid].translation)) < TOL["fk"]


def test_fk_rejects_an_unsupported_joint_by_name():
    pm = pin.Model()
    j = pm.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(UnsupportedJoint, match="'ball' is a JointModelSpherical"):
        KinematicChain(pm, [j])


# -------------------------------------------------------------------- compiled vs NumPy fields
@needs_jit
@pytest.mark.parametrize("terrain_name", ["flat", "slope", "rough", "heightmap"])
@pytest.mark.parametrize("name", [*sorted(URDF), "odd"])
def test_compiled_matches_numpy_on_random_states(rovers, name, terrain_name):
    model = rovers[name]
    wc = WheelContact(model, terrains()[terrain_name])
    assert wc._compiled and wc._chain is not None
    data = model.create_data()
    rng = np.random.default_rng(17)
    for k in range(60):
        q = rover_q(model, rng)
        v = rng.normal(0.0, 10.0 ** rng.uniform(-4, 1), model.nv)  # standstill to fast
        if k % 3 == 0 and model.floating:  # lower the rover so that some wheels touch
            q[2] -= rng.uniform(0.0, 0.6)
        data.compute(q, v)
        ref = wc._compute_numpy(data, v)
        assert_states_agree(wc.compute(data, v, q), ref, f"{name}/{terrain_name} q")
        assert_states_agree(wc.compute(data, v), ref, f"{name}/{terrain_name} oMi")


@needs_jit
def test_compiled_fields_are_new_arrays_each_call(rovers):
    """A caller (the recorder, a law's state) may keep a ContactState across steps."""
    model = rovers["rocker_bogie"]
    wc = WheelContact(model, terrains()["flat"])
    data = model.create_data()
    rng = np.random.default_rng(1)
    q1, v1 = computed_state(model, data, rng)
    cs1 = wc.compute(data, v1, q1)
    kept = {name: getattr(cs1, name).copy() for name in FIELDS}
    q2, v2 = computed_state(model, data, rng)
    cs2 = wc.compute(data, v2, q2)
    for name in FIELDS:
        assert np.array_equal(getattr(cs1, name), kept[name]), name
        assert not np.shares_memory(getattr(cs1, name), getattr(cs2, name)), name
    assert cs2.A_w.flags.c_contiguous and cs2.u_c.flags.c_contiguous
    assert cs2.A_w.reshape(model.nw, 6, model.nv).base is not None  # reshapes without a copy


# --------------------------------------------------------------------------------- edge cases
def _testbed_state(model, v_carriage, omega, depth):
    q = model.neutral()
    q[model.iq("vertical_joint")] = -depth
    v = np.zeros(model.nv)
    v[model.iv("carriage_joint")] = v_carriage
    v[model.iv("wheel_joint")] = omega
    return q, v


@needs_jit
@pytest.mark.parametrize("case, v_carriage, omega, depth, s_sign", [
    ("clear of the ground", 0.3, 1.0, -0.5, None),
    ("exactly at the surface", 0.3, 1.0, 0.0, None),
    ("standstill", 0.0, 0.0, 0.01, 0),
    ("creep below the slip ε", 2e-4, 1e-3, 0.01, None),
    ("locked wheel dragged: s = -1", 0.3, 0.0, 0.01, -1),
    ("skid s < 0", 0.2, 0.7 * 0.2 / 0.15, 0.02, -1),
    ("drive s > 0", 0.2, 0.2 / (0.15 * 0.7), 0.02, 1),
    ("spinning in place: s = 1", 0.0, 2.0, 0.02, 1),
    ("reversing", -0.2, -0.2 / (0.15 * 0.8), 0.02, 1),
])
def test_compiled_matches_numpy_on_testbed_edge_cases(rovers, case, v_carriage, omega, depth,
                                                      s_sign):
    model = rovers["single_wheel_testbed"]
    for terrain_name in ("flat", "slope", "heightmap"):
        wc = WheelContact(model, terrains()[terrain_name])
        data = model.create_data()
        q, v = _testbed_state(model, v_carriage, omega, depth - 0.1)  # "flat" is at z = 0.1
        data.compute(q, v)
        cs = wc.compute(data, v, q)
        assert_states_agree(cs, wc._compute_numpy(data, v), case)
        # the slips are contact_laws.kinematics' arithmetic
        r = wc.r
        assert np.allclose(cs.slip, slip_ratio(cs.v_x, r * cs.omega), rtol=0, atol=1e-15)
        assert np.allclose(cs.slip_angle, slip_angle(cs.v_x, cs.v_y), rtol=0, atol=1e-15)
        if terrain_name == "flat":  # the case is the one its name says
            assert cs.z[0] == pytest.approx(max(depth, 0.0), abs=1e-12)
            if depth != 0.0:
                assert cs.in_contact[0] == (depth > 0)
            if s_sign is not None:
                assert np.sign(cs.slip[0]) == s_sign, cs.slip


@needs_jit
@pytest.mark.parametrize("beta", [0.3, 1.2, math.pi / 2 - 1e-3, 2.5, -1.4])
def test_compiled_matches_numpy_at_large_slip_angles(rovers, beta):
    model = rovers["four_wheel"]
    wc = WheelContact(model, terrains()["slope"])
    data = model.create_data()
    q = model.neutral()
    v = np.zeros(model.nv)
    v[0], v[1] = 0.5 * math.cos(beta), 0.5 * math.sin(beta)  # base velocity at β to its heading
    data.compute(q, v)
    cs = wc.compute(data, v, q)
    assert_states_agree(cs, wc._compute_numpy(data, v), f"beta {beta}")
    assert np.max(np.abs(cs.slip_angle)) > 0.2


@needs_jit
def test_compiled_matches_numpy_with_an_axle_along_the_normal(rovers):
    """A rover on its side: ‖a × n‖ ≤ 1e-9, so t falls back to e_x in both paths."""
    model = rovers["four_wheel"]
    wc = WheelContact(model, terrains()["flat"])
    data = model.create_data()
    q = model.neutral()
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(math.pi / 2, 0.0, 0.0)).coeffs()
    v = np.random.default_rng(4).normal(size=model.nv)
    data.compute(q, v)
    cs = wc.compute(data, v, q)
    assert_states_agree(cs, wc._compute_numpy(data, v), "on its side")
    assert np.array_equal(cs.W_R_C[:, :, 0], np.tile([1.0, 0.0, 0.0], (model.nw, 1)))


@needs_jit
def test_a_q_that_is_not_datas_is_refused(rovers):
    model = rovers["rocker_bogie"]
    wc = WheelContact(model, terrains()["flat"])
    data = model.create_data()
    rng = np.random.default_rng(6)
    q, v = computed_state(model, data, rng)
    q_other = q.copy()
    q_other[model.iq("left_rocker_joint")] += 1e-3
    with pytest.raises(ValueError, match="not the configuration of the last data.compute"):
        wc.compute(data, v, q_other)
    wc.compute(data, v, q)  # and the matching q is accepted


@needs_jit
def test_a_new_pinocchio_data_is_picked_up(rovers):
    """data.J is read once per Pinocchio Data object; a new RoverData must not reuse the old."""
    model = rovers["rocker_bogie"]
    wc = WheelContact(model, terrains()["slope"])
    rng = np.random.default_rng(9)
    for _ in range(3):
        data = model.create_data()
        q, v = computed_state(model, data, rng)
        assert_states_agree(wc.compute(data, v, q), wc._compute_numpy(data, v), "new data")


# ----------------------------------------------------------------------------------- fallbacks
@needs_jit
def test_unsupported_joint_falls_back_to_data_placements(rovers, monkeypatch):
    def refuse(*args, **kwargs):
        raise UnsupportedJoint("joint 'x' is a JointModelSpherical")

    monkeypatch.setattr(contact_mod, "KinematicChain", refuse)
    model = rovers["rocker_bogie"]
    with pytest.warns(UserWarning, match="reads data.oMi instead"):
        wc = WheelContact(model, terrains()["slope"])
    assert wc._compiled and wc._chain is None
    data = model.create_data()
    rng = np.random.default_rng(2)
    q, v = computed_state(model, data, rng)
    assert_states_agree(wc.compute(data, v, q), wc._compute_numpy(data, v), "no chain")


def test_numpy_path_without_numba(rovers, monkeypatch):
    """ROVER_SIM_JIT=0 (``_jit.ENABLED`` false): compute is the NumPy reference and ignores q."""
    monkeypatch.setattr(contact_mod._jit, "ENABLED", False)
    model = rovers["rocker_bogie"]
    wc = WheelContact(model, terrains()["slope"])
    assert not wc._compiled
    data = model.create_data()
    rng = np.random.default_rng(12)
    q, v = computed_state(model, data, rng)
    cs, ref = wc.compute(data, v, q), wc._compute_numpy(data, v)
    for name in FIELDS:
        assert np.array_equal(getattr(cs, name), getattr(ref, name)), name


# ------------------------------------------------------------- ContactData: the in-place workspace
def _contact(rovers, monkeypatch, compiled: bool, name="rocker_bogie", terrain="slope"):
    """A WheelContact on the compiled path or (``_jit.ENABLED`` off) the NumPy path."""
    if compiled and not _jit.ENABLED:
        pytest.skip("Numba disabled (ROVER_SIM_JIT=0)")
    if not compiled:
        monkeypatch.setattr(contact_mod._jit, "ENABLED", False)
    model = rovers[name]
    wc = WheelContact(model, terrains()[terrain])
    assert wc._compiled == compiled
    return model, wc


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("terrain_name", ["flat", "heightmap"])
def test_compute_into_contact_data_equals_new_arrays(rovers, monkeypatch, compiled, terrain_name):
    """``out=cd`` writes what a call without it returns, bit for bit, into the same arrays
    (views of the one buffer) every call; the arrays are those of a ContactState."""
    model, wc = _contact(rovers, monkeypatch, compiled, terrain=terrain_name)
    data, cd = model.create_data(), wc.create_data()
    ids = {name: id(getattr(cd, name)) for name in FIELDS}
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, v = computed_state(model, data, rng, lower=0.6)
        fresh = wc.compute(data, v, q)
        cd._raw.fill(0xFF)          # NaN floats, non-0/1 bools: a field left unwritten shows
        assert wc.compute(data, v, q, out=cd) is cd
        assert_states_agree(cd, wc._compute_numpy(data, v), "out=cd vs NumPy reference")
        for name in FIELDS:
            a, b = getattr(cd, name), getattr(fresh, name)
            assert a.shape == b.shape and a.dtype == b.dtype, name
            assert np.array_equal(a, b, equal_nan=a.dtype != bool), name
            assert id(a) == ids[name] and np.shares_memory(a, cd._raw), name
    assert cd.A_w.flags.c_contiguous and cd.u_c.flags.c_contiguous


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_contact_data_copy_outlives_the_next_compute(rovers, monkeypatch, compiled):
    model, wc = _contact(rovers, monkeypatch, compiled)
    data, cd = model.create_data(), wc.create_data()
    rng = np.random.default_rng(6)
    q1, v1 = computed_state(model, data, rng)
    kept = wc.compute(data, v1, q1, out=cd).copy()
    ref1 = wc.compute(data, v1, q1)
    q2, v2 = computed_state(model, data, rng)
    wc.compute(data, v2, q2, out=cd)
    assert type(kept) is ContactState
    for name in FIELDS:
        assert np.array_equal(getattr(kept, name), getattr(ref1, name)), name
        assert not np.shares_memory(getattr(kept, name), cd._raw), name
    assert not np.array_equal(kept.A_w, cd.A_w)  # cd moved on to q2


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_contact_data_survives_pickle_and_deepcopy_as_views(rovers, monkeypatch, how):
    """A copied ContactData (or a simulator copied with it) must still fill the arrays its law
    reads: a plain copy of each field would leave them stale views of nothing."""
    import copy
    import pickle

    model, wc = _contact(rovers, monkeypatch, True, terrain="flat")
    data, cd = model.create_data(), wc.create_data()
    rng = np.random.default_rng(7)
    q, v = computed_state(model, data, rng)
    wc.compute(data, v, q, out=cd)
    cd2 = pickle.loads(pickle.dumps(cd)) if how == "pickle" else copy.deepcopy(cd)
    assert not np.shares_memory(cd2._raw, cd._raw)
    for name in FIELDS:
        assert np.array_equal(getattr(cd2, name), getattr(cd, name)), name
        assert np.shares_memory(getattr(cd2, name), cd2._raw), name
    q2, v2 = computed_state(model, data, rng)
    ref = wc.compute(data, v2, q2)
    wc.compute(data, v2, q2, out=cd2)
    for name in FIELDS:
        assert np.array_equal(getattr(cd2, name), getattr(ref, name)), name


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_out_that_is_not_this_contacts_data_is_refused(rovers, monkeypatch, compiled):
    model, wc = _contact(rovers, monkeypatch, compiled)
    other = WheelContact(rovers["four_wheel"], terrains()["flat"])
    data = model.create_data()
    q, v = model.neutral(), np.zeros(model.nv)
    data.compute(q, v)
    fresh = wc.compute(data, v, q)
    for bad in (other.create_data(), fresh.copy(), dataclasses.replace(wc.create_data())):
        with pytest.raises(ValueError, match="out is not a ContactData of this WheelContact"):
            wc.compute(data, v, q, out=bad)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_simulator_fills_one_contact_data_and_the_recorder_keeps_copies(compiled):
    """The run loop's contact is the simulator's workspace (the next step overwrites it); what
    must outlive a step — LawRecorder's records — is copied."""
    from rover_sim.scenario import build, load_scenario
    from rover_sim.testing import record_law

    from .conftest import SCENARIOS

    if compiled and not _jit.ENABLED:
        pytest.skip("Numba disabled (ROVER_SIM_JIT=0)")
    sim, q0, v0 = build(load_scenario(SCENARIOS / "rocker_bogie_flat_sand.toml", law="bekker"))
    sim.compiled = compiled
    model, wc = sim.model, sim.contact
    d_ref = model.create_data()

    def fresh(q, v):
        d_ref.compute(q, v)
        return wc.compute(d_ref, v, q)

    res1 = sim.step(q0, v0, 0.0, sim.initial_state())
    kept = res1.contact.copy()
    res2 = sim.step(res1.q, res1.v, sim.h, res1.state)
    assert res2.contact is res1.contact is sim._cd
    for name in FIELDS:
        assert np.array_equal(getattr(kept, name), getattr(fresh(q0, v0), name)), name
        assert np.array_equal(getattr(res2.contact, name), getattr(fresh(res1.q, res1.v), name)), name
    records = record_law(sim, q0, v0, 0.05, every=10)
    z = np.array([rec[0].z for rec in records])
    assert len(records) == 5 and np.all(np.ptp(z, axis=0) > 1e-6)  # the rover settles: z moves
    assert np.array_equal(z[0], fresh(q0, v0).z)
