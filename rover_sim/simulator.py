"""The simulator: a constant :class:`Simulator` and the :class:`SimData` a step fills (DESIGN §4).

At step k with step size h, with everything evaluated at (q_k, v_k):

    M̃ Δv = h (f − c + A_wᵀ λ_w) + Âᵀ μ,        Â (v_k + Δv) = b̂,        v_{k+1} = v_k + Δv
    M̃ = M + h D − h A_wᵀ G A_w,                G = ∂λ_w/∂u_c (block diagonal per wheel)
    q_{k+1} = q_k ⊕ h v_{k+1}                  (Pinocchio's integrate; rover_sim.step.integrate_q)

``μ = h λ̂`` are the constraint impulses; ``λ̂`` are outputs (on the test bed the carriage row's
multiplier is the drawbar pull, the wheel-spin row's the axle torque).  ``D`` is the implicit
damping of the speed servos (:mod:`rover_sim.actuation`); ``Â`` stacks the joint rows ``A`` and
the rows a constraint law asks for (ideal rolling).  The KKT system is solved through its Schur
complement with a tiny regularisation (``contact_laws.numerics``); unilateral rows by an active
set (:mod:`rover_sim.step`).

Like Pinocchio's ``Model``/``Data``: the :class:`Simulator` is constant (model, terrain, law,
actuation, and every table the kernels read); ``data = sim.create_data()`` holds everything a
step overwrites (Pinocchio's data, the contact workspace, the KKT and law scratch, q, v, t and
the law state).  Data flow of one step, :meth:`Simulator.advance`:

1. Pinocchio's two passes at (q, v): ``crba`` in the WORLD convention (``M``, upper triangle,
   and with it the placements and ``J``, as ``computeJointJacobians`` would give them),
   ``nonLinearEffects`` (``c``);
2. one compiled call (:func:`rover_sim.step._fused` for a law with a kernel): contact geometry,
   actuation, the URDF joint damping (implicit in D), the Delassus operator if the law needs it,
   the law's kernel, the joint limits, joint friction and body contacts
   (:mod:`rover_sim.body_contact`: their impulse p joins f as p/h), the KKT solve, the
   configuration update, the law's state update and the body points' stick anchors;
3. the divergence check on ``max |v_{k+1}|`` (the kernel returns it).

A law without a kernel (a plain-NumPy plug-in) takes the generic path: the same kernels, with the
law's :meth:`~contact_laws.base.ContactLaw.evaluate` and ``advance`` called in Python between them.
The integrator never asks which law it holds.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from contact_laws.numerics import Q_MATCH_TOL
from contact_laws.base import (MODE_DYNAMICS, MODE_ROWS, ContactLaw, ContactProblem, LawOutput,
                               wrench_rows)

from . import step as S
from .actuation import Actuation, JointCommand
from .body_contact import BodyContactParams, Extras, body_anchors
from .contact import ContactState, WheelContact
from .model import RoverModel
from .deformable import N_W as N_WH, DeformableTerrain, _sample, surface, wheel_frames
from .terrain import Terrain


class SimulationDiverged(RuntimeError):
    def __init__(self, step: int, t: float, what: str):
        super().__init__(f"simulation diverged at step {step} (t = {t:.6g} s): {what}")
        self.step, self.t, self.what = step, t, what


class ContradictoryConstraints(SimulationDiverged):
    """Constraint rows that cannot all hold (the KKT rank check of :mod:`rover_sim.step`)."""

    def __init__(self, step: int, t: float):
        RuntimeError.__init__(self, f"at step {step} (t = {t:.6g} s) the constraint rows contradict "
                              "each other: rank-deficient rows whose targets disagree (e.g. "
                              "ideal_rolling on a rig that prescribes slip)")
        self.step, self.t, self.what = step, t, "contradictory constraints"


@dataclass
class StepResult:
    """One step from (q, v, t): the new state, and what acted over the step (copies)."""

    q: np.ndarray
    v: np.ndarray
    state: Any
    contact: ContactState        # at (q_k, v_k)
    lam_applied: np.ndarray      # (nw, 6) wrench on the wheels at C over the step
    tau: np.ndarray              # (nv,) actuator efforts applied (servo and torque commands)
    row_names: tuple[str, ...]   # names of the joint rows
    lam_rows: np.ndarray         # multipliers λ̂ of the joint rows (forces / torques)
    v_abs_max: float = math.nan  # max |v_{k+1}| (NaN if not finite)
    power: float = math.nan      # τ·v_{k+1}, W


_NO_N, _NO_H = np.zeros((0, 3)), np.zeros(0)
_WORLD = pin.Convention.WORLD     # crba then also fills J and the joint placements
_NO_FACTOR = np.zeros((0, 0))


class SimData:
    """Everything one step overwrites (made by :meth:`Simulator.create_data`).

    After :meth:`Simulator.advance`: ``q, v, t, state`` are the new state; ``q_prev, v_prev,
    t_prev, state_prev`` the state the step started from; ``contact`` (a
    :class:`~rover_sim.contact.ContactData`) its contact at (q_prev, v_prev); ``lam_out`` the
    wrench applied over the step, ``tau`` the actuator efforts, ``mu`` the joint-row impulses
    (``mu / h`` the multipliers), ``vmax`` and ``power``; ``xw`` the joint-limit and
    body-contact stage's workspace (:meth:`rover_sim.body_contact.Extras.workspace`) and ``bst``
    the body points' stick anchors (reset to zero by :meth:`reset`).  These arrays, and a packed law
    state, are overwritten by the next steps: copy what must last (``contact.copy()``)."""

    def __init__(self, sim: "Simulator"):
        m, nw, nv, nJ = sim.model, sim.nw, sim.model.nv, sim.actuation.n_rows
        self.rover = m.create_data()
        pd = self.rover.pin_data
        # views of Pinocchio's storage, allocated once with the Data and never moved
        self.M, self.nle, self.J = pd.M, pd.nle, pd.J
        self.contact = sim.contact.create_data()
        self.raw = self.contact._raw
        # the packed workspace of the fused step (rover_sim.step.work_shapes); the fields are views
        fields = S.work_shapes(nw, nv, nJ, sim.n_W, sim.n_Lr)
        self.wf = np.zeros(sum(int(np.prod(shape)) for _, shape in fields))
        o = 0
        for name, shape in fields:
            n = int(np.prod(shape))
            setattr(self, name, self.wf[o:o + n].reshape(shape))
            o += n
        self.wb = np.zeros(12 * nw, dtype=np.bool_)
        # joint limits, friction and body contacts (rover_sim.body_contact): workspace, the terrain
        # under each body point, and the body points' stick anchors (state, double-buffered)
        ex = sim.extras
        self.xw = np.zeros(ex.n_work)
        self.nH = np.zeros((ex.n_pts, 4))
        self.bst = np.zeros((ex.n_pts, 4))
        self.bst_next = np.zeros((ex.n_pts, 4))
        self.mask, self.uni = self.wb[:6 * nw].reshape(nw, 6), self.wb[6 * nw:].reshape(nw, 6)
        # a deformable terrain's cells (rover_sim.deformable) and the surface its wheels read
        self.terrain = (sim.deform.create_data(nw, *sim._soil_kn[2:], h=sim.h)
                        if sim.deform is not None else None)
        self.n_w5, self.H_w = np.zeros((nw, 5)), np.zeros(nw)
        self.wh = np.zeros((nw, N_WH))
        self.O, self.ax, self.H_b = np.zeros((nw, 3)), np.zeros((nw, 3)), np.zeros(nw)
        self.n_b = np.zeros((nw, 3))
        self.q, self.v = m.neutral(), np.zeros(nv)
        self.q_prev, self.v_prev = self.q.copy(), self.v.copy()
        self.t = self.t_prev = self.t0 = 0.0
        self.k = 0                   # steps taken since reset
        self.state = self.state_prev = None
        self.vmax = self.power = math.nan
        self._st_bufs = (None, None)    # the packed law state's two buffers, owned by this data

    def next_state_buffer(self) -> np.ndarray:
        """The buffer the fused step writes the new packed state into: of this data's two the one
        that is not the current state (a caller's state array is never written)."""
        a, b = self._st_bufs
        if a is None or a.shape != self.state.shape:
            a, b = np.empty_like(self.state), np.empty_like(self.state)
            self._st_bufs = (a, b)
        return b if self.state is a else a

    def reset(self, q: np.ndarray, v: np.ndarray, t: float = 0.0, state: Any = None) -> None:
        """Start from (q, v) at time t with the law state ``state`` (the simulator's initial
        state if None)."""
        self.q = np.array(q, dtype=float)
        self.v = np.array(v, dtype=float)
        self.q_prev, self.v_prev = self.q.copy(), self.v.copy()
        self.t = self.t_prev = self.t0 = float(t)
        self.k = 0
        self.state = self.state_prev = state
        self.bst[:] = 0.0
        if self.terrain is not None:
            self.terrain.z_prev[:] = 0.0


class Simulator:
    """Steps a rover with a contact law on a terrain; constant after construction."""

    def __init__(self, model: RoverModel, terrain: Terrain, law: ContactLaw,
                 commands: Sequence[JointCommand] = (), h: float = 1e-3, gravity: float = 9.81,
                 baumgarte: float = 0.2, v_max: float = 1e3, joint_modes=None,
                 body_contact: BodyContactParams | None | bool = None):
        # a private copy of the Pinocchio model: gravity is the simulator's, and the caller's
        # RoverModel stays constant (two simulators with different gravity may share it)
        model = dataclasses.replace(model, pin_model=pin.Model(model.pin_model))
        model.set_gravity(gravity)
        self.model, self.terrain, self.law = model, terrain, law
        self.h, self.gravity = float(h), float(gravity)
        self.baumgarte, self.v_max = float(baumgarte), float(v_max)
        self.nw = model.nw
        self.contact = WheelContact(model, terrain)
        self.deform = terrain if isinstance(terrain, DeformableTerrain) else None
        self._soil_kn = self._terrain_soil(law)
        self._base_plane = None
        if self.deform is not None:
            from .terrain import Flat, Slope

            base = self.deform.base
            if type(base) in (Flat, Slope):
                gx, gy = base.gradient(np.zeros(1), np.zeros(1))
                n0 = base.normal(np.zeros(1), np.zeros(1))[0]
                self._base_plane = np.array([base.z0, gx[0], gy[0], *n0], dtype=float)
            if not self.contact.chain:
                raise ValueError("terrain.deformable: needs the wheels' kinematic chain from q "
                                 "(a joint type rover_sim._fk does not support)")
        self.actuation = Actuation(model, commands)
        self.commands = self.actuation.commands
        self.row_names = self.actuation.row_names
        self._A_J = np.ascontiguousarray(self.actuation.A_J)
        # joints whose URDF limits, damping and friction the step applies: every 1-dof joint but
        # those a scenario calls "free" and those a hold or velocity row already prescribes
        modes = dict(joint_modes or {})
        prescribed = {j for c in self.commands if c.kind in ("hold", "velocity") for j in c.joints}
        self.joint_modes = {j: ("held" if j in prescribed else modes.get(j, "passive"))
                            for j in model.joint_index if j != "root_joint"}
        passive = {j: m == "passive" for j, m in self.joint_modes.items()}
        bc = body_contact if isinstance(body_contact, BodyContactParams) else BodyContactParams()
        self.body_params = bc if body_contact is not False else None
        from .terrain import Flat, Slope
        # body points see a deformable terrain's base (rover_sim.deformable: its limits)
        body_terrain = self.deform.base if self.deform is not None else terrain
        plane = type(body_terrain) in (Flat, Slope)
        self.extras = Extras(model, passive, bc, body_terrain, plane, self.baumgarte,
                             body_contact is not False)
        self._xi, self._xf = self.extras.xi, self.extras.xf
        # wheel i's rows of A_w vanish outside the columns that support it: (count, columns)
        self._sup = np.zeros((self.nw, 1 + model.nv), dtype=np.int64)
        for i in range(self.nw):
            cols = np.flatnonzero(self.contact.support[i] > 0.0)
            self._sup[i, 0] = cols.size
            self._sup[i, 1:1 + cols.size] = cols
        self._jt = S.joint_table(model.pin_model)
        self._ti, self._tf = self.contact.tables
        self._r = np.ascontiguousarray(self.contact.r, dtype=float)
        self._b = np.ascontiguousarray(self.contact.b, dtype=float)
        self.kernel = law.kernel()
        pair = S.FUSED.get(self.kernel.evaluate) if self.kernel is not None else None
        fused = None if pair is None else pair[0 if self.extras.n_pts else 1]
        # the one compiled call per step needs the wheel chain from q and a joint table
        self._fused = fused if (self.contact.chain and self._jt is not None) else None
        if self.kernel is not None:
            self.mode = self.kernel.mode
            rows = self.kernel.rows if self.mode == MODE_DYNAMICS else None
        else:
            self.mode = MODE_DYNAMICS if law.needs_dynamics else -1
            rows = None
        self.sel = wrench_rows(self.nw, rows) if self.mode == MODE_DYNAMICS else np.zeros(0, np.int64)
        self.n_W = len(self.sel)
        self.n_Lr = model.nv if self.mode == MODE_DYNAMICS else 0
        self._G0 = np.zeros((self.nw, 6, 6))
        if self._fused is not None:
            self._ci, self._cf = S.pack_constants(
                self.actuation.ops, self.actuation.vals, self._sup, self._jt, self.sel, self._A_J,
                self._r, self._b, self.h, self.gravity, self.baumgarte, self.contact.plane,
                self.nw, model.nv, self.n_W, self.n_Lr)

    def _terrain_soil(self, law):
        """(k (nw,), n, k_0, A_u, H_c): the law's soil as a deformable terrain's cells need it
        (k = k_c/b + k_φ per wheel; H_c the cut its cohesion holds); a law without a soil presses
        ruts with no pressure, and their walls hold no cut."""
        if self.deform is None:
            return None
        from .deformable import critical_height

        soil = law.soil if law.uses_soil else None   # checklist item 2 (contact_laws.base)
        if soil is None:
            return np.zeros(self.nw), 1.0, self.deform.unload_k0, self.deform.unload_A_u, 0.0
        k = np.array([soil.pressure_modulus(b) for b in self.contact.b])
        h_c = critical_height(soil.cohesion, soil.friction_angle, soil.density, self.gravity)
        return k, soil.n, soil.unload_k0, soil.unload_A_u, h_c

    # ------------------------------------------------------------------------------ data
    def create_data(self) -> SimData:
        return SimData(self)

    def initial_state(self) -> Any:
        """The law's initial state, as the step carries it (packed for a law with a kernel)."""
        st = self.law.initial_state(self.nw)
        if self._fused is not None:
            packed = self.law.pack_state(st, self.nw)
            return st if packed is None else packed   # None: not ready (generic step first)
        return st

    def law_state(self, state: Any) -> Any:
        """The law's own view of a state the step carries (:meth:`initial_state`)."""
        if self._fused is not None and isinstance(state, np.ndarray):
            return self.law.unpack_state(state, self.nw)
        return state

    @property
    def fused(self) -> bool:
        """True when one compiled call does the step after Pinocchio (the law has a kernel)."""
        return self._fused is not None

    # ---------------------------------------------------------------------------- stepping
    def dynamics_passes(self, data: SimData) -> None:
        """Step 1: Pinocchio's passes at (data.q, data.v)."""
        pm, pd = self.model.pin_model, data.rover.pin_data
        pin.crba(pm, pd, data.q, _WORLD)    # M, and J and the placements (WORLD convention)
        pin.nonLinearEffects(pm, pd, data.q, data.v)

    def advance(self, data: SimData) -> None:
        """One step in place (module docstring); raises :class:`SimulationDiverged`."""
        if data.state is None:
            data.state = self.initial_state()
        self.dynamics_passes(data)
        self.kernel_step(data)

    def kernel_step(self, data: SimData) -> None:
        """Steps 2–3, after :meth:`dynamics_passes` (the benchmarks time the two apart)."""
        q, v, t, h = data.q, data.v, data.t, self.h
        cmd_val, cmd_rate = self.actuation.values(t, h)
        if self.deform is not None:
            n_w, H_w = self._deformed_surface(data, q)
        else:
            n_w, H_w = (_NO_N, _NO_H) if self.contact.plane else \
                self._under_centres(data, q, self.terrain)
        q_next, v_next = data.q_prev, data.v_prev          # the buffers of two steps ago
        if self._fused is not None and isinstance(data.state, np.ndarray):
            kern = self.kernel
            st_next = data.next_state_buffer()
            self._body_surface(data, q)
            status, vmax, power, err = self._fused(
                q, v, data.M, data.nle, data.J, cmd_val, cmd_rate, self._ti, self._tf, n_w, H_w,
                self._ci, self._cf, kern.prm, kern.tab, data.state, st_next, data.raw, data.wf,
                data.wb, q_next, v_next, data.nH, self._xi, self._xf, data.bst, data.bst_next,
                data.xw)
            if status == 11:         # the law's own solve was singular (status 10 + 1)
                status = 1
            elif status >= 10:
                raise ValueError(f"law '{self.law.name}': per-wheel arrays of inconsistent shapes")
        else:
            status, vmax, power, err, st_next = self._generic(data, cmd_val, cmd_rate, n_w, H_w,
                                                              q_next, v_next)
        if status == S.STATUS_CONTRADICTORY:
            raise ContradictoryConstraints(data.k, t)
        if status:
            raise np.linalg.LinAlgError("Singular matrix")
        if err > Q_MATCH_TOL:
            raise ValueError(f"contact: q does not match Pinocchio's data (off by {err:.1e})")
        data.q_prev, data.v_prev, data.q, data.v = q, v, q_next, v_next
        data.state_prev, data.state = data.state, st_next
        data.bst, data.bst_next = data.bst_next, data.bst
        data.t_prev = t
        data.k += 1
        data.t = data.t0 + data.k * h    # no accumulated round-off
        data.vmax, data.power = vmax, power
        if not vmax <= self.v_max:
            self._diverged(data, vmax)
        if data.terrain is not None:
            self._press_terrain(data)

    def _deformed_surface(self, data: SimData, q: np.ndarray):
        """Step 1 of rover_sim.deformable: the base surface under each wheel centre and the
        deformed surface and history just outside its patch."""
        td = data.terrain
        if self._base_plane is not None:     # Flat, Slope: one call
            surface(q, self._ti, self._tf, self._base_plane, td.hk, td.hv, td.P, td.prm, self._r,
                    self._b, td.z_prev, data.O, data.ax, data.n_b, data.H_b, data.n_w5, data.H_w)
        else:
            self._under_centres(data, q, self.deform.base)
            _sample(td.hk, td.hv, td.P, td.prm, data.O, data.ax, self._r, self._b, td.z_prev,
                    data.n_b, data.H_b, data.n_w5, data.H_w)  # the frames are computed: the read
        return data.n_w5, data.H_w

    def _under_centres(self, data: SimData, q: np.ndarray, terrain):
        """Normal and height of ``terrain`` (not a plane: asked in Python) under each wheel centre
        at q, into ``data.n_b, data.H_b``; the centres and spin axes into ``data.O, data.ax``
        (one computation of the centres for the rigid and the deformable terrain alike)."""
        wheel_frames(q, self._ti, self._tf, data.O, data.ax)
        x, y = data.O[:, 0], data.O[:, 1]
        data.n_b[:] = terrain.normal(x, y)
        data.H_b[:] = terrain.height(x, y)
        return data.n_b, data.H_b

    def _press_terrain(self, data: SimData) -> None:
        """Step 3 of rover_sim.deformable: every wheel in contact writes its patch (the contact
        of the step just taken, at its start)."""
        k, n = self._soil_kn[:2]
        data.terrain.press(data.contact, data.H_b, data.n_b, self._r, self._b, k, n, data.wh)

    def _generic(self, data, cmd_val, cmd_rate, n_w, H_w, q_next, v_next):
        """Step 2 for a law without a kernel: the same kernels around the law's Python calls."""
        q, v, t, h = data.q, data.v, data.t, self.h
        if self.contact.chain:
            err = S.contact_actuate(q, v, data.J, cmd_val, cmd_rate, h, self.baumgarte, self._ti,
                                    self._tf, n_w, H_w, self.contact.plane, self.actuation.ops,
                                    self.actuation.vals, data.raw, data.f, data.D, data.b_J)
        else:  # placements from Pinocchio's data (a joint the compiled chain does not know)
            self.contact.compute(data.rover, v, None, out=data.contact)
            err = 0.0
            S.actuate(q, v, cmd_val, cmd_rate, h, self.baumgarte, self.actuation.ops,
                      self.actuation.vals, data.f, data.D, data.b_J)
        S._bc.damp(v, self._xi, self._xf, data.f, data.D)
        cd = data.contact
        dyn = _Dynamics(self, data, v) if self.mode == MODE_DYNAMICS else None
        problem = self.problem(cd, t, dyn)
        state = self.law_state(data.state)
        out: LawOutput = self.law.evaluate(problem, state)
        use_G = out.G is not None
        G = np.ascontiguousarray(out.G, dtype=float) if use_G else self._G0
        lam = np.ascontiguousarray(out.lam_w, dtype=float)
        rows = out.rows
        if rows is not None:
            mask, target, uni = (np.ascontiguousarray(rows.mask, dtype=np.bool_),
                                 np.ascontiguousarray(rows.target, dtype=float),
                                 np.ascontiguousarray(rows.unilateral, dtype=np.bool_))
        else:
            mask, target, uni = data.mask, data.target, data.uni
        Lr = dyn.Lr if (dyn is not None and dyn.built and not use_G) else _NO_FACTOR
        jt = self._jt if self._jt is not None else _NO_JT
        self._body_surface(data, q)
        if S._bc.extras_stage(q, v, data.M, data.nle, data.f, data.D, h, cd.A_w, lam, G, use_G,
                              self._sup, self._A_J, data.b_J, data.J, data.nH, self._xi,
                              self._xf, data.bst, data.xw) != 0:
            return 1, 0.0, 0.0, err, None
        S._bc.add_impulse(data.f, data.xw, h, self.model.nv)
        status, vmax, power = S.solve_update(
            rows is not None, data.M, data.nle, data.f, data.D, h, cd.A_w, cd.u_c, lam, G, use_G,
            self._sup, self._A_J, data.b_J, v, Lr, mask, target, uni, jt, q, v_next, data.hv,
            data.mu, data.mu_w, data.u_next, data.lam_out, data.tau, q_next)
        if status == 0 and self._jt is None:
            q_next[:] = pin.integrate(self.model.pin_model, q, data.hv)
        if status == 0:
            power = S._bc.extras_finish(v_next, h, self._xi, self._xf, data.xw, data.bst,
                                        data.bst_next, data.tau, power)
        data.lam[:] = lam
        st_next = self.law.advance(problem, state, data.u_next, data.lam_out) if status == 0 else None
        if st_next is not None and self._fused is not None:   # ready now: the fused step next
            packed = self.law.pack_state(st_next, self.nw)
            st_next = st_next if packed is None else packed
        return status, vmax, power, err, st_next

    def _body_surface(self, data: SimData, q: np.ndarray) -> None:
        """Terrain normal and height under each body point's anchor (terrains that are not a
        plane are asked in Python, as for the wheels)."""
        ex = self.extras
        if ex.n_pts and not ex.plane:
            anchors = np.empty((ex.n_pts, 3))
            body_anchors(q, self._xi, self._xf, anchors)
            x, y = anchors[:, 0], anchors[:, 1]
            data.nH[:, :3] = self.terrain.normal(x, y)
            data.nH[:, 3] = self.terrain.height(x, y)

    def problem(self, cs: ContactState, t: float, dyn=None) -> ContactProblem:
        """The law's view of one step (the generic path and the law-recording observer)."""
        return ContactProblem(h=self.h, t=t, r=self.contact.r, b=self.contact.b, z=cs.z,
                              in_contact=cs.in_contact, u_c=cs.u_c, omega=cs.omega, v_x=cs.v_x,
                              v_y=cs.v_y, v_z=cs.v_z, slip=cs.slip, slip_angle=cs.slip_angle,
                              gravity=self.gravity, dyn=dyn, depth=cs.depth, z_r=cs.z_r,
                              z_u=cs.z_u)

    def dynamics(self, data: SimData) -> "_Dynamics":
        """The Delassus operator of the step ``data`` last took (its M, c, f, D and joint rows
        are still in ``data``): for recording a law's inputs."""
        return _Dynamics(self, data, data.v_prev)

    def _diverged(self, data: SimData, vmax: float):
        k, t = data.k - 1, data.t_prev
        if not (np.all(np.isfinite(data.q)) and np.all(np.isfinite(data.v))):
            raise SimulationDiverged(k, t, "state is not finite")
        raise SimulationDiverged(k, t, f"a velocity reached {vmax:.3g} (limit {self.v_max:g})")

    def step(self, data: SimData, q: np.ndarray, v: np.ndarray, t: float, state: Any) -> StepResult:
        """One step from (q, v, t, state), results copied out (tests, interactive use; the run
        loop uses :meth:`advance`)."""
        data.reset(q, v, t, state)
        self.advance(data)
        state = data.state.copy() if isinstance(data.state, np.ndarray) else data.state
        return StepResult(data.q.copy(), data.v.copy(), state, data.contact.copy(),
                          data.lam_out.copy(), data.tau.copy(), self.row_names,
                          data.mu / self.h, data.vmax, data.power)


_NO_JT = np.zeros((0, 3), dtype=np.int64)


class _Dynamics:
    """The step's Delassus operator for a law with ``needs_dynamics`` (lazy, once per set of
    rows): :func:`rover_sim.step.dyn_build` on the step's M̃, joint rows and A_w at velocity v."""

    def __init__(self, sim: Simulator, data: SimData, v: np.ndarray):
        self._sim, self._data, self._v = sim, data, v
        self.Lr = np.empty((sim.model.nv, sim.model.nv))
        self.built = False
        self._W: dict = {}
        self._u_free = None

    def _build(self, rows):
        sim, d = self._sim, self._data
        sel = wrench_rows(sim.nw, rows)
        W, u_free = np.empty((sel.size, sel.size)), np.empty((sim.nw, 6))
        if not S.dyn_build(d.M, d.nle, d.f, d.D, sim.h, d.contact.A_w, sel, sim._A_J, d.b_J,
                           self._v, W, u_free, self.Lr):
            raise np.linalg.LinAlgError("Singular matrix")
        self._W[rows], self._u_free, self.built = W, u_free, True
        return W

    def delassus(self, rows=None):
        rows = None if rows is None else tuple(rows)
        W = self._W.get(rows)
        return W if W is not None else self._build(rows)

    def u_free(self):
        if not self.built:
            self._build(None)
        return self._u_free
