"""CMC6 with forward-dynamics knees: the secondary coordinates integrated with their inertia.

The controller is :class:`~knee_ocp.solvers.cmc.ComputedMuscleControl` on the whole model: every
unlocked coordinate, each knee's secondary ones included (tibiofemoral adduction, rotation and three
translations; the patellofemoral six when the patella is free), is a state of the forward
simulation, ``M(q) a = R F + tau_lig(q) + tau_contact(q) - b(q, v, f_ext)``: the patella and the
tibia move under the ligaments, the elastic-foundation contacts and the muscles with their own
mass, nothing holds them in equilibrium. Only the other coordinates are tracked.

**The controls' QP** sees the knee through the quasi-static mode's condensation
(:mod:`~knee_ocp.solvers.cmc6`), linearised at each window start about the *integrated* state
instead of a solved equilibrium: with ``r_s`` the generalized force that the ligaments, contacts,
tendons (their tensions at the current fibre states) and the multibody loads (gravity, the ground
reactions carried up the leg, the tracking law's accelerations, secondary accelerations zero) leave
on the secondary coordinates, ``K = dr_s/dq_s`` at fixed muscle forces, the knee's response over the
window is taken as the linearised equilibrium ``q_s = q_s0 - K^-1 r_s + G_p d q_p + G_F d F``, and the
ligaments' and contacts' load on flexion as ``tau_p0 + C (-K^-1 r_s) + D_p d q_p + E d F``
(:meth:`~knee_ocp.solvers.cmc6._Knee.condense`); the controls' prediction of the window's end (the
path lengths the excitations are solved along) moves the secondary coordinates along that tangent.
The tracked accelerations the QP constrains are
those of the tracked coordinates with the secondary ones following that response (the stated
option: "linearise the knee's response over the window"). Why not the tracked rows of
``M^-1 (R F + tau - b)`` at the window's state: the quadriceps pull only the patella, whose 0.09 kg
takes their force at first; their effect on knee flexion comes through the patellar tendon once the
patella has moved, within a millisecond (the knee's stiff modes, up to 1-2 kHz), while the
instantaneous rows see only the reaction on the femur: on the default model in loading response
(t = 0.45 s) a vastus's newton accelerates knee flexion by -0.34 rad/s^2 in those rows against
+0.63 condensed (rectus femoris -0.53 / +0.41, biceps femoris long head +0.33 / -0.24): the wrong
sign over the window. No equilibrium is solved after the first window (a linearisation costs one knee
Jacobian: about 30 ms per knee), and nothing is reset at a window start: the states run on.

**The forward simulation** of each window: SciPy's ``Radau`` (implicit, order 5, L-stable) on the
whole state ``(q, v, activations, fibre lengths)`` with the full right-hand side at every
evaluation (the paths, mass matrix, RNEA with the external loads, each knee's ligaments and
elastic-foundation contacts) and ``rtol`` the setup's integrator tolerance (1e-5 by default);
``atol`` ``1e-2 rtol`` on the tracked coordinates and the activations, ``rtol`` on the tracked
speeds, ``_SECONDARY_ATOL`` = 1e-6 (m or rad) on the secondary coordinates and
``_SECONDARY_SPEED_ATOL`` = 1e-3 on their speeds, ``1e-4 rtol`` m on fibre lengths. The Jacobian
given to Radau (:meth:`ForwardDynamicsKneeCMC.jacobian`; within 0.1 % of central differences of the
right-hand side): the knees' elastic-foundation and ligament stiffness
(:func:`~knee_ocp.knee.equilibrium.knee_jacobian` on the secondary coordinates and flexion), their
muscles' moment-arm change at the current tensions (``-sum F d2l/dq2``: the quadriceps on the
patella's rotations, whose inertia is tiny), the tendons' stiffness through the paths
(``-R diag(dF/dl_mt) R^T``), the fibre states and their coupling to the skeleton; the mass matrix
where the Jacobian is taken. The stiffest modes are the patella's (up to about 1.2e4 rad/s, 1.8 kHz,
on the default knee in loading response): Radau's steps follow their ringing, about 250 right-hand
sides and 3 Jacobians per 0.01 s window on the default model in mid stance.

Before the first window the knees are solved as the quasi-static mode solves them (the passive
equilibrium before CMC's initialisation, then the loaded equilibrium at the first window start
with the tendon continuity, ``v_s = G_p v_p``): the forward simulation starts at rest on the knee's
slow manifold.

Outputs: :class:`~knee_ocp.solvers.cmc6.CMC6Result` with ``knee_model = "forward"`` and one
:class:`~knee_ocp.solvers.cmc6.KneeSeries` per knee at **every output sample** (the contact loads
are functions of the states): secondary coordinates, tibiofemoral contact (total, medial, lateral)
and patellofemoral forces, the knee muscles' tensions; ``max_force``, ``max_moment`` the largest
net force and moment the ligaments, contacts and muscles leave on the secondary coordinates (what
their inertia, gravity and the leg's loads balance), ``converged`` True, ``iterations`` 0.

Approximations (state them with results): the QP's model of the knee is linear over a window (its
flexion load ``E d F`` and the tangent ``G_p``) and quasi-static in every secondary direction, the
plant is neither: the next window's linearisation corrects the first, nothing the second. The
ligaments have no damping (their Blankevoort springs only; OpenSim's default damping, 0.003 N s per
unit strain, would be negligible) and the contacts none, so the modes that the controls' steps at
window starts excite ring on, damped only by the muscles' force-velocity: the stiff ones by
micrometres (tens of newtons of contact force at about 1 kHz), the knee's softest, the tibia's axial
rotation carrying the foot's inertia, by degrees, which moves the hamstrings' and quadriceps' paths
by tenths of a millimetre and their tendon forces 5-10 % off the plan.

Measured. Short runs from mid stance (``tests/test_cmc6_forward.py``, 0.43-0.46 s): knees within
0.06 degrees, contact within 1.3 % (compartments 3.3 % of the total) of the quasi-static mode's,
secondary coordinates within 0.31 mm and 0.98 degrees (tibial rotation) of it. Over the default
model's whole gait cycle (``benchmarks/bench_cmc6.py``, 0-1.05 s, 101 windows, all QPs solved) the
forward mode does **not** yet track as the quasi-static mode does: knee flexion median 1.9/1.0
degrees (right/left; 4.6/3.3 at most) against 0.25/0.43; the first window's out-of-balance start
(CMC's initialisation leaves the left foot accelerating at -1600 rad/s^2 about its subtalar axis)
swings the left tibia's rotation by 2 degrees in 10 ms and the left subtalar joint drifts by up to 31
degrees; the tibiofemoral contact at the quasi-static window starts is 1.10/0.82 BW RMS apart
(36/33 % of the quasi-static mean, higher on average), tibial rotation 1.6 degrees RMS apart. 3.7 s
per window (2.4 times the quasi-static mode's 1.5 s; 220-260 right-hand sides and 4-5 Jacobians
per window). From mid stance (0.40-0.70 s) knee flexion drifts to 5 degrees by late stance. An
extrapolation of the patella's response to the force change over the window into the controls'
prediction (tried) helped from mid stance (3.8 degrees at most) and made the whole cycle worse (11
degrees): not kept.
"""

from __future__ import annotations

import sys
import time as _time
from types import SimpleNamespace

import numpy as np

from knee_ocp.knee.equilibrium import EquilibriumSettings, evaluate_knee, knee_jacobian
from knee_ocp.solvers.cmc import ComputedMuscleControl, MuscleStates, integrate_window
from knee_ocp.solvers.cmc6 import CMC6Result, KneeSeries, QuasiStaticKneeCMC

__all__ = ["ForwardDynamicsKneeCMC"]

_SECONDARY_ATOL = 1e-6         # m or rad: Radau's absolute tolerance on the secondary coordinates
_SECONDARY_SPEED_ATOL = 1e-3   # m/s or rad/s: on the secondary coordinates' speeds
_SPEED_ATOL = 1.0              # times rtol, rad/s or m/s: on the tracked coordinates' speeds
_TENDON_STEP = 1e-7            # m, central difference of the tendon force over the path length


class ForwardDynamicsKneeCMC(ComputedMuscleControl):
    """CMC with forward-dynamics 6-DOF knees (module notes).

    Parameters
    ----------
    model, actuators, tasks, lower, upper, desired, loads, window, fast_target, rtol
        As :class:`~knee_ocp.solvers.cmc.ComputedMuscleControl`; no task may track a knee's
        secondary coordinate.
    knees : sequence of KneeModel
        The 6-DOF knees (one primary coordinate each, flexion), on ``model``.
    start : (n_coordinates,), optional
        Where the first equilibrium starts (the model's default pose by default).
    settings : EquilibriumSettings
        Of the two equilibria before the first window, and the knee Jacobians' steps.
    """

    def __init__(self, model, actuators, tasks, lower, upper, desired, knees, loads=None, window=0.01,
                 fast_target=True, rtol=1e-5, start=None, settings=EquilibriumSettings()):
        # the controls: the quasi-static mode's controller (tracked coordinates, the knee condensed)
        self.planner = QuasiStaticKneeCMC(model, actuators, tasks, lower, upper, desired, knees, loads, window,
                                          fast_target, rtol, start=start, settings=settings)
        super().__init__(model, actuators, tasks, lower, upper, desired, loads, window, fast_target, rtol,
                         method="Radau")
        self.settings = settings
        self.knees = self.planner.knees
        for kn in self.knees:
            kn.sim_data = kn.knee.create_data()     # the right-hand side's (the planner keeps kn.kdata)
            kn.jac_data = kn.ext.create_data()
            kn.sim_cols = np.array([self.free_pos[int(c)] for c in np.concatenate([kn.s, [kn.p]])], int)
        self.secondary = np.concatenate([kn.s for kn in self.knees])
        self.secondary_pos = np.array([self.free_pos[int(c)] for c in self.secondary], int)
        rows = [model.independent.index(c) for c in self.free]
        self._rows = np.array(rows, int)
        self.knee_seconds = 0.0
        self.jacobian_evaluations = 0
        self._starts = 0

    # -- the QP: the planner's (module notes) -------------------------------------------------------
    def compute_controls(self, t, qc, vc, states, window=None):
        return self.planner.compute_controls(t, qc, vc, states, window)

    def _predicted(self, qc, vc):
        """The planner's prediction (the knees' secondary coordinates along the linearisation): for
        the controls' end-of-window state only; the integration's states are never moved."""
        return self.planner._predicted(qc, vc)

    def _full(self, q_free, v_free, template):
        # every unlocked coordinate is integrated: nothing to prescribe (the planner's prediction is
        # for the controls' end-of-window state only)
        return self._assembled(q_free, v_free, template)

    def _window_start(self, t, qc, vc, states, window):
        self._starts += 1
        if self._starts <= 2:
            # before the initialisation (passive) and at the first window (loaded, tendon continuity):
            # the quasi-static mode's equilibria, the start of the forward simulation
            return self.planner._window_start(t, qc, vc, states, window)
        start = _time.perf_counter()
        ac, fext, vmt = self.planner.window_loads(t, qc, vc, window)
        for kn in self.knees:
            kn.tendons.hold(states.fiber_length[kn.cols], states.activation[kn.cols], vmt[kn.cols])
            kn.tendons.springs = True
            kn.multibody.hold(vc, ac, fext)
            tension, _ = kn.tendons.tension(self.model, kn.kdata.data, qc)
            ev = evaluate_knee(kn.ext, kn.kdata, qc, kn.loads)
            kn.condense(qc, tension, self.settings, ev=ev, residual=ev.tau[kn.s])
            kn.tendons.springs = True
        self.knee_seconds += _time.perf_counter() - start
        return qc, vc

    # -- the plant: the whole model with the knees' ligaments and contacts ---------------------------
    def knee_forces(self, qc) -> np.ndarray:
        """The knees' ligament and contact generalized forces on the integrated coordinates, (n_free,)."""
        tau = np.zeros(self.model.n_coordinates)
        for kn in self.knees:
            ev = evaluate_knee(kn.knee, kn.sim_data, qc, ())
            tau += ev.tau
        if self.model.couplers:
            k = self.model.coupling_jacobian(np.asarray(qc)[list(self.model.independent)])
            return (k.T @ tau)[self._rows]
        return tau[self.free]

    def _knee_stiffness(self, qc, tension) -> np.ndarray:
        """``d tau / d q`` (n_free, n_free) of each knee's ligaments, contacts and, at fixed muscle
        tensions ``tension`` (n_muscles,), its muscles' moment arms (``-sum F d2l/dq2``: the
        quadriceps' on the patella's rotations), on its secondary coordinates and flexion."""
        nf = len(self.free)
        out = np.zeros((nf, nf))
        for kn in self.knees:
            evaluate_knee(kn.ext, kn.jac_data, qc, ())
            j = knee_jacobian(kn.ext, kn.jac_data, qc, (), self.settings)
            kn.tendons.fixed, kn.tendons.springs = tension[kn.cols], False
            j += kn.tendons.calc_diff(self.model, kn.jac_data.data, qc, kn.ext.secondary)
            kn.tendons.springs = True
            out[np.ix_(kn.sim_cols, kn.sim_cols)] += j
        return out

    def accelerations(self, t, qc, vc, activation, fiber_length, excitation, other_controls):
        """``(a_free, adot, lmdot)``: the accelerations of the integrated coordinates and the muscle
        states' derivatives at ``t`` with muscle excitations ``excitation`` and the other actuators'
        controls ``other_controls``."""
        r, mass, bias, lmt, vmt, _ = self._terms(qc, vc, t, f_opt=False)
        adot, lmdot, ft = self.dynamics.derivatives(activation, fiber_length, excitation, lmt, vmt)
        tau = r[:, :self.nm] @ ft + r[:, self.nm:] @ (other_controls * self.f_scale_other) + self.knee_forces(qc)
        return np.linalg.solve(mass, tau - bias), adot, lmdot

    def simulate(self, t0, t1, qc, vc, states, u_prev, u_new, t_eval):
        """The whole model over ``[t0, t1]`` by Radau (module notes); returns the final ``(qc, vc,
        states)`` and the samples at ``t_eval`` as :meth:`ComputedMuscleControl.simulate`."""
        nf, nm = len(self.free), self.nm
        template = qc.copy()
        self._u = u_new[:nm]
        h = t1 - t0
        du = u_new[nm:] - u_prev[nm:]

        def rhs(t, y):
            qcur, vcur = self._full(y[:nf], y[nf:2 * nf], template)
            acc, adot, lmdot = self.accelerations(t, qcur, vcur, y[2 * nf:2 * nf + nm], y[2 * nf + nm:], self._u,
                                                  u_prev[nm:] + (t - t0) / h * du)
            self.rhs_evaluations += 1
            return np.concatenate([y[nf:2 * nf], acc, adot, lmdot])

        def jac(t, y):
            return self.jacobian(t, y, template, self._u)

        y0 = np.concatenate([qc[self.free], vc[self.free], states.activation, states.fiber_length])
        atol = self.absolute_tolerance()
        start = _time.perf_counter()
        end, samples, _ = integrate_window(rhs, t0, t1, y0, t_eval, "Radau", self.rtol, atol, jac)   # (rhs counts)
        self.integrate_seconds += _time.perf_counter() - start
        q_end, v_end = self._full(end[:nf], end[nf:2 * nf], template)
        return q_end, v_end, MuscleStates(end[2 * nf:2 * nf + nm].copy(), end[2 * nf + nm:].copy()), samples

    def jacobian(self, t, y, template, excitation) -> np.ndarray:
        """The Jacobian Radau is given (module notes) at ``t`` and the state ``y = (q_free, v_free,
        activations, fibre lengths)``, the other coordinates from ``template``, muscle excitations
        ``excitation`` (n_muscles,)."""
        nf, nm = len(self.free), self.nm
        qcur, vcur = self._full(y[:nf], y[nf:2 * nf], template)
        a, lm = y[2 * nf:2 * nf + nm], y[2 * nf + nm:]
        r, mass, _, lmt, vmt, _ = self._terms(qcur, vcur, t, bias=False, f_opt=False)
        daa, dla, dll, dlmt, dfl = self._muscle_jacobian(a, lm, excitation, lmt, vmt, full=True)
        e = _TENDON_STEP
        dyn = self.dynamics
        dft = (dyn.tendon_force(lm, lmt + e, a, vmt) - dyn.tendon_force(lm, lmt - e, a, vmt)) / (2 * e)
        rm = r[:, :nm]
        stiffness = self._knee_stiffness(qcur, dyn.tendon_force(lm, lmt, a, vmt)) - (rm * dft[None, :]) @ rm.T
        self.jacobian_evaluations += 1
        j = np.zeros((y.size, y.size))
        j[:nf, nf:2 * nf] = np.eye(nf)
        j[nf:2 * nf, :nf] = np.linalg.solve(mass, stiffness)
        j[nf:2 * nf, 2 * nf + nm:] = np.linalg.solve(mass, rm * dfl)
        ia = np.arange(nm) + 2 * nf
        il = ia + nm
        j[ia, ia] = daa
        j[il, ia] = dla
        j[il, il] = dll
        j[il, :nf] = -dlmt[:, None] * rm.T
        return j

    def absolute_tolerance(self) -> np.ndarray:
        """Radau's ``atol`` per state (module notes)."""
        nf, nm = len(self.free), self.nm
        q, v = np.full(nf, self.rtol * 1e-2), np.full(nf, self.rtol * _SPEED_ATOL)
        q[self.secondary_pos] = _SECONDARY_ATOL
        v[self.secondary_pos] = _SECONDARY_SPEED_ATOL
        return np.concatenate([q, v, np.full(nm, self.rtol * 1e-2),
                               np.full(nm, self.rtol * 1e-4)])

    def integrator_statement(self, n_windows=0) -> dict:
        """The forward integration as run: method, tolerances, right-hand sides and Jacobians per window."""
        return {"method": "Radau (scipy solve_ivp), whole state (secondary coordinates included), full right-hand "
                          "side; Jacobian: knee contact, ligament and muscle-path stiffness, tendon stiffness through "
                          "the paths, fibre states",
                "rtol": self.rtol,
                "atol": {"coordinates_activations": self.rtol * 1e-2, "tracked_speeds": self.rtol * _SPEED_ATOL,
                         "secondary_coordinates": _SECONDARY_ATOL, "secondary_speeds": _SECONDARY_SPEED_ATOL,
                         "fiber_length_m": self.rtol * 1e-4},
                "right_hand_sides_per_window": self.rhs_evaluations / max(n_windows, 1),
                "jacobians_per_window": self.jacobian_evaluations / max(n_windows, 1)}

    # -- a run --------------------------------------------------------------------------------------
    def run(self, t0, t1, progress=False, sample_dt=0.001, report=None) -> CMC6Result:
        report = sys.stderr if report is None else report
        res = super().run(t0, t1, progress, sample_dt, report)
        res.solve_seconds = self.planner.solve_seconds   # the QPs are the planner's
        start = _time.perf_counter()
        knees = [self._series(kn, res) for kn in self.knees]
        self.knee_seconds += _time.perf_counter() - start + self.planner.knee_seconds
        weight = float(sum(b.mass for b in self.model.spec.bodies) * np.linalg.norm(self.model.spec.gravity))
        return CMC6Result(**vars(res), knees=knees, knee_seconds=self.knee_seconds, body_weight=weight,
                          controller=self, knee_model="forward")

    def _series(self, kn, res) -> KneeSeries:
        """The knee at every output sample: contacts at the integrated pose, the reported tendon forces."""
        series = KneeSeries(kn.series.name, kn.series.secondary_names, kn.series.muscle_names)
        names = list(res.names)
        cols = [names.index(m) for m in kn.muscle_names]
        tendons = kn.tendons
        for k, t in enumerate(res.time):
            t0 = _time.perf_counter()
            tension = res.force[k, cols]
            tendons.fixed, tendons.springs = tension, False
            ev = evaluate_knee(kn.knee, kn.sim_data, res.qc[k], (tendons,))
            f = ev.residual[~kn.knee.rotational]
            m = ev.residual[kn.knee.rotational]
            done = SimpleNamespace(evaluation=ev, qc=res.qc[k], converged=True,
                                   max_force=float(np.abs(f).max(initial=0.0)),
                                   max_moment=float(np.abs(m).max(initial=0.0)), message="")
            kn.record(t, done, tension, 0, _time.perf_counter() - t0, series=series)
        tendons.springs = True
        return series.freeze()

