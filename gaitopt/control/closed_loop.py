"""Multi-step hybrid closed-loop simulation (thesis §5.3).

The plant is the model with the *true* parameters; the controller uses the estimated
ones.  The pieces, each in its own module:

* the control period and a chunk of K periods, compiled CasADi Functions
  (:mod:`gaitopt.control.period`); the run calls the chunk and looks at its ends only,
  falling back to single periods where an event happens;
* falls, ground contacts and which contacts are heel strikes
  (:mod:`gaitopt.control.events`); impact and relabelling use the true model; the
  reference then restarts (t_ref = time since the last heel strike) and the SMC integral
  state is reset to zero; a step of several phases (knee locks,
  :mod:`gaitopt.model.phases`) goes from one to the next at its guard (the knee strike);
* the tracking metrics of eq. (5.1) (:mod:`gaitopt.control.metrics`), over completed
  steps only.
"""
from __future__ import annotations

import functools
import time
from dataclasses import replace

import numpy as np

from gaitopt.control.events import (Contact, classify_contact, contact_loss,
                                    contact_loss_reason, fall_reason, first_stop, ground_gap,
                                    guard_masks, locate_contact_loss, locate_guard,
                                    locate_touchdown)
from gaitopt.control.laws import check_actuation, gain_vector, parametric_law, reference_function
from gaitopt.control.metrics import metrics
from gaitopt.control.loop_functions import build_loop_functions
from gaitopt.control.period import EVENT_NAMES, out_rows
from gaitopt.control.smc_design import (check_sampling, design_smc, sampling_margin,
                                        uncertainty_corners)
from gaitopt.control.settings import SimulationSettings, passes_through
from gaitopt.control.spec import ControllerSpec, Push, Sample, Uncertainty
from gaitopt.control.stance import StanceContactLog
from gaitopt.control.result import SimResult
from gaitopt.control.trace import Trace, Walk
from gaitopt.control.stairs import Stairs
from gaitopt.core.errors import SpecError
from gaitopt.core.gait import Gait
from gaitopt.model.robot import Robot

_FOOT_Y, _GUARD = EVENT_NAMES.index("foot_y"), EVENT_NAMES.index("phase_guard")


class ClosedLoop:
    """Controller + plant for one (controller, reference gait, uncertainty); build once.

    ``true_model`` is any :class:`~gaitopt.model.robot.Robot`; its step's phases
    (:mod:`gaitopt.model.phases`: knee locks) are walked one after the other.  Computed
    torque and sliding mode need every coordinate actuated, ``hzd_io`` every joint but the
    ankle, ``zero_torque`` nothing.  A robustness study's loop (``study=True``) takes the
    estimate's link parameters at run time.  ``estimated`` replaces the controller's model
    (by default the true robot with the uncertainty's errors).

    The controller's gains enter the compiled loop as an input, so :meth:`run` can walk
    the same closed loop with other λ, α, η (``gains``) without recompiling.  Raises
    SpecError (naming ``controller.eta``) when η violates the sampling condition
    T_f α η_i λ_max(D̂⁻¹) < 2 and the controller file does not allow it.
    """

    def __init__(self, true_model: Robot, spec: ControllerSpec, gait: Gait,
                 uncertainty: Uncertainty | None = None,
                 settings: SimulationSettings | None = None, study: bool = False,
                 stairs: Stairs | None = None, estimated: Robot | None = None):
        check_actuation(true_model, spec)
        # the stairs walked: given, or those the gait was designed for (its step_height)
        self.stairs = stairs if stairs is not None else Stairs.for_gait(gait)
        self.model, self.spec, self.gait = true_model, spec, gait
        self.uncertainty = uncertainty or spec.uncertainty
        self.settings = s = settings or SimulationSettings()
        u = self.uncertainty
        self.n = n = true_model.n
        # the controller's model: given, else the true robot with the uncertainty's errors
        self.estimated = (estimated if estimated is not None
                          else true_model.scaled(u.e_m, u.e_I, u.e_l, u.e_d))
        self.rows = out_rows(n)
        # legs without knees: the swing foot passes through the ground mid-step, and only
        # its coming down onto the ground this far ahead is a contact (events.contact_masks)
        self.through_least = (s.min_step_length_fraction * gait.step_length
                              if passes_through(s, true_model) else None)
        corners = uncertainty_corners(true_model, u) if spec.kind == "smc" else []
        self.smc_design = design_smc(spec, true_model, self.estimated, gait, u, corners)
        if self.smc_design is not None and self.smc_design.alpha != spec.alpha:
            self.spec = spec = replace(spec, alpha=self.smc_design.alpha)   # designed α
        self.eta = None if self.smc_design is None else self.smc_design.eta
        self.sampling_margin = None if self.eta is None else sampling_margin(
            spec, self.estimated, gait, self.eta, corners)
        check_sampling(spec, self.sampling_margin)
        self.gains = gain_vector(spec, self.eta, n)
        self.study = study
        self.estimate = self.estimated.parameter_vector()
        self.law = parametric_law(spec.kind, self.estimated, spec.torque_limit,
                                  runtime_model=study, hzd=gait.info.get("hzd"))
        self.reference = reference_function(gait)
        self.functions = fns = build_loop_functions(
            true_model, spec.kind, self.law, self.reference, spec.control_period, s, study)
        self.phases, self.symbolic, self.compiled = fns.phases, fns.symbolic, fns.compiled
        self.period_fn, self.chunk_fn = fns.period_functions[0], fns.chunk_functions[0]
        self.touchdown_fn = fns.touchdown.fn
        self._touch, self._push = fns.touchdown, fns.push
        self._extra: tuple = ()            # (model, NOISE) of the current run (study)

    # ----------------------------------------------------------------- run
    def max_periods(self, steps: int | None = None) -> int:
        """An upper bound on the control periods a run of ``steps`` steps can take (each
        step ends by twice the reference period), plus one chunk: the rows ``noise`` needs."""
        steps = self.settings.steps if steps is None else steps
        per_step = int(np.ceil(2 * self.gait.step_period / self.spec.control_period)) + 2
        return steps * per_step + self.settings.chunk

    def run(self, steps: int | None = None, gains: np.ndarray | None = None,
            chunked: bool = True, *, estimate: np.ndarray | None = None,
            noise: np.ndarray | None = None, push: Push | None = None,
            start: np.ndarray | None = None) -> SimResult:
        """Walk ``steps`` steps (default from the settings) from ``start`` (a post-impact
        state; default the reference's first sample); never raises for a fall.
        ``gains`` (λ, α, η_0..η_4) replace the controller's for this run; ``chunked =
        False`` calls the generated C once per control period (the same arithmetic).

        A study loop (``study=True``) also takes ``estimate`` (the estimated robot's link
        parameters, ``parameter_vector()``, default the controller's own), ``noise`` (a row
        of 2n per control period added to what the controller measures; zero past the
        end) and ``push``."""
        steps = self.settings.steps if steps is None else steps
        gains = self.gains if gains is None else np.asarray(gains, float)
        self._set_study_inputs(steps, estimate, noise, push)
        q0, dq0, _ = self.gait.sample(0.0)
        x0 = np.r_[q0, dq0] if start is None else np.asarray(start, float).copy()
        w = Walk(x=x0, z=np.zeros(self.n), forces=StanceContactLog(self.settings), push=push)
        wall0, reason = time.perf_counter(), ""
        while len(w.strikes) < steps and not reason:
            reason = self._walk_periods(w, gains, chunked)
        wall = time.perf_counter() - wall0
        if w.step_start[-1] == w.trace.n:
            w.step_start.pop()
        return self._result(w, reason, wall)

    def _walk_periods(self, w: Walk, gains, chunked: bool) -> str:
        """Walk from ``w`` until a chunk ends quietly or something happens in it (a fall, a
        phase's guard, a touchdown); the fall's reason, or '' to go on."""
        s, Tf, T_ref = self.settings, self.spec.control_period, self.gait.step_period
        TAU, ERR, QD, EV = (self.rows[k] for k in ("tau", "e", "q_d", "events"))
        ground = self._ground(w.stance_x[-1])
        w.x, w.push, cut = self._pending_push(w.x, w.push, len(w.strikes) + 1, w.t_ref,
                                              w.forces)
        X, Z, TR, OUT = self._advance(w.x, w.z, w.t_ref, gains, chunked, w.j, w.phase)
        n, ev = len(TR), OUT[:, EV]
        guard = w.guard if self.phases[w.phase].guard is not None else None
        k, starts, late, fall = first_stop(w.t_ref, X, TR, ev, T_ref, s, ground,
                                           self.through(w.gap), guard)
        quiet = k == n                              # nothing happened in this chunk
        if cut is not None and cut <= k:
            k, quiet = cut, True
        w.j += k
        ts = np.full(n + 1, Tf)                         # period start times (t += Tf)
        ts[0] = w.t
        np.add.accumulate(ts, out=ts)
        if k:
            x_start = np.vstack([w.x[None, :], X[:k - 1]])
            w.trace.add(ts[:k], x_start, OUT[:k, TAU], OUT[:k, QD],
                        np.abs(OUT[:k, ERR]).sum(axis=1), starts[:k])
            w.forces.add(ts[:k], ev[:k])
            w.lifted = w.lifted or bool((ev[:k, _FOOT_Y] > 0).any())
            w.gap, w.guard = ground_gap(ev[k - 1], ground), float(ev[k - 1, _GUARD])
        if quiet:
            w.x, w.z, w.t_ref, w.t = X[k - 1], Z[k - 1], float(TR[k - 1]), float(ts[k])
            return ""
        if k:
            w.x, w.z = X[k - 1], Z[k - 1]
        w.t_ref, w.t = float(starts[k]), float(ts[k])
        if late[k]:
            return (f"no heel strike within twice the reference period ({2 * T_ref:.3f} s) "
                    f"in step {len(w.strikes) + 1}")
        o = OUT[k]
        w.trace.add(w.t, w.x, o[TAU], o[QD], np.abs(o[ERR]).sum(), w.t_ref)
        if fall[k]:
            return self._fall(w.x, w.z, w.t, w.t_ref, X[k], ev[k], gains, w.j,
                              len(w.strikes) + 1, w.forces, phase=w.phase)
        if guard is not None and guard_masks(ev[k:k + 1], w.guard)[0]:
            return self._phase_event(w, o, gains)
        if guard is not None:
            return (f"scuff at t = {w.t:.3f} s: the swing foot reached the ground before its "
                    f"knee straightened (in the {self.phases[w.phase].name} phase)")
        return self._heel_strike(w, o, gains, ground)

    def _heel_strike(self, w: Walk, out, gains, ground) -> str:
        """The touchdown in this period: a heel strike starts the next step; else the
        reason of the fall."""
        contact, loss = self._touchdown(w.trace, w.x, w.z, w.t, w.t_ref, out, gains, w.lifted,
                                        w.j, ground, w.forces, len(w.strikes) + 1, w.phase)
        w.j += 1
        if loss:
            w.contact = None
            return loss
        if not contact.heel_strike:
            w.contact = contact
            return f"scuff at t = {contact.t:.3f} s, x = {contact.foot_x:.3f} m: {contact.why}"
        w.strikes.append(contact)
        w.stance_x.append(w.stance_x[-1] + contact.foot_x)
        w.x, w.z, w.t_ref, w.t = contact.x_plus, np.zeros(self.n), 0.0, contact.t
        w.lifted, w.contact, w.gap, w.phase, w.guard = False, None, 0.0, 0, 0.0
        w.step_start.append(w.trace.n)
        return ""

    def _phase_event(self, w: Walk, out, gains) -> str:
        """The phase's guard in this period (the knee strike): located, the stance foot's
        contact checked up to it, the event's admissibility (the knee closing onto its
        stop) checked, the reset applied and the next phase begun."""
        period = self.period_call(w.j, w.phase)
        dt = locate_guard(period, w.x, w.z, w.t_ref, self.spec.control_period, gains)
        x_m, z_m, *_, ev = period(w.x, w.z, w.t_ref, dt, gains)
        if contact_loss(ev, self.settings):
            return self._fall(w.x, w.z, w.t, w.t_ref, x_m, ev, gains, w.j, len(w.strikes) + 1,
                              w.forces, until=dt, phase=w.phase)
        w.forces.add(np.array([w.t]), ev[None, :])
        x_p, rate = self.functions.resets[w.phase](x_m)
        if not rate[0] < 0:
            return (f"knee opened at t = {w.t + dt:.4f} s: the swing knee reached its stop "
                    f"while bending (flexion rate {rate[0]:+.3g} rad/s), not closing onto it")
        w.trace.add(w.t + dt, x_m, out[self.rows["tau"]], out[self.rows["q_d"]],
                    np.abs(out[self.rows["e"]]).sum(), w.t_ref + dt)
        w.j += 1
        w.x, w.z, w.t_ref, w.t = x_p, z_m, w.t_ref + dt, w.t + dt
        w.phase_events.append((w.t, self.phases[w.phase].name))
        w.phase, w.guard = w.phase + 1, 1.0
        return ""

    def through(self, gap_before: float):
        """The ``through`` argument of :func:`~gaitopt.control.events.first_stop` when the
        swing foot passes through the ground (``gap_before``: its height above the ground
        at the start of the periods scanned), else None."""
        return None if self.through_least is None else (self.through_least, gap_before)

    def _fall(self, x, z, t, t_ref, x_next, events, gains, j: int, step: int,
              forces: StanceContactLog, until: float | None = None, phase: int = 0) -> str:
        """The reason of a fall in the period from (x, z) at ``t``; a lift or slip located
        inside it (before ``until`` into the period: a touchdown), its extremes up to then
        recorded."""
        kind = contact_loss(events, self.settings)
        if not kind or not np.all(np.isfinite(events)):
            forces.add(np.array([t]), events[None, :])
            return fall_reason(x_next, events, t, self.spec.control_period, self.settings)
        period = self.period_call(j, phase)
        dt = locate_contact_loss(period, x, z, t_ref, until or self.spec.control_period,
                                 gains, self.settings, kind)
        ev = period(x, z, t_ref, dt, gains)[5]
        forces.add(np.array([t]), ev[None, :])
        forces.lost(kind, t + dt, step, ev)
        return contact_loss_reason(kind, ev, t + dt, self.settings, step)

    def period_call(self, j: int = 0, phase: int = 0):
        """One control period as a call (x, z, t_ref, dt, gains) -> (x_next, z_next, tau,
        e, q_d, events) of NumPy arrays (compiled when the loop is), in ``phase`` of the
        step, with the study inputs of period ``j`` (a study loop)."""
        extra, call = self._extras(j), self.functions.periods[phase]
        return (lambda *a: call(*a, *extra)) if extra else call

    def chunk_call(self, j: int = 0, phase: int = 0):
        """``settings.chunk`` control periods as a call (x, z, t_ref, gains) -> (X, Z,
        T_ref, OUT) of NumPy arrays (flattened column by column), in ``phase`` of the step,
        with the study inputs from period ``j`` (a study loop)."""
        extra, call = self._extras(j, self.settings.chunk), self.functions.chunks[phase]
        return (lambda *a: call(*a, *extra)) if extra else call

    def touchdown(self, x_minus: np.ndarray, t_ref: float) -> list[np.ndarray]:
        """The true model's touchdown at ``x_minus`` (:func:`~gaitopt.control.period
        .build_touchdown`): (foot_x, foot_vy, impulse, old_foot_vy, x_plus, q_d)."""
        return self._touch(x_minus, t_ref)

    def _set_study_inputs(self, steps: int, estimate, noise, push) -> None:
        """A study run's estimate and its noise rows (zero past the given ones); a loop
        that is not a study's takes none of them."""
        if not self.study:
            if estimate is not None or noise is not None or push is not None:
                raise ValueError("estimate, noise and push need a study loop (study=True)")
            return
        est = self.estimate if estimate is None else np.asarray(estimate, float)
        rows = self.max_periods(steps) + self.settings.chunk
        NOISE = np.zeros((rows, 2 * self.n))
        if noise is not None:
            noise = np.asarray(noise, float)
            NOISE[:min(rows, len(noise))] = noise[:rows]
        self._extra = (est, NOISE)

    def _ground(self, stance_x: float):
        """The tread's height under the swing foot as a function of its x (stairs), or
        None on level ground and slopes."""
        return None if self.stairs is None else functools.partial(self.stairs.ground, stance_x)

    def _pending_push(self, x, push: Push | None, step: int, t_ref: float,
                      forces: StanceContactLog):
        """Apply a push that is due now (recording the impulse it asks of the stance
        foot's ground); else the periods until it (None if none is pending in this step).
        Returns (x, the push still pending, periods).

        The push's own ground impulse is recorded, not judged: the push is idealised as
        instantaneous, and about half of a study's pushes then ask the ground for a small
        negative normal impulse (some 0.5 N s per 40 N s of push), which a real push of
        more than a few milliseconds gets from the robot's weight (m g = 293 N).  What the
        controller asks of the foot after the push is checked at every RK4 step."""
        if push is None or push.step != step:
            return x, push, None
        cut = int(np.ceil((push.time - t_ref) / self.spec.control_period - 1e-9))
        if cut > 0:
            return x, push, cut
        x_plus, ground = self._push(x, push.impulse)
        forces.pushed(ground)
        return x_plus, None, None

    def run_sample(self, sample: Sample, steps: int | None = None,
                   gains: np.ndarray | None = None) -> SimResult:
        """Walk one robustness sample (a study loop only): the estimate from the sample's
        per-link errors on the *true* parameters, its measurement noise and its push."""
        steps = self.settings.steps if steps is None else steps
        sizes = tuple(len(row) for row in sample.errors)
        if sizes != tuple(self.model.parameter_groups):
            raise SpecError(f"the sample's errors have {list(sizes)} entries for m, I, l, d; "
                            f"{self.model.name} has {list(self.model.parameter_groups)} "
                            "(links stance foot to swing foot; a chain's masses add its hip "
                            "and feet)", source=self.spec.source or None, key="sample.e_m")
        return self.run(steps, gains, estimate=sample.estimate(self.model.parameter_vector()),
                        noise=sample.noise(self.max_periods(steps) + self.settings.chunk,
                                           self.n), push=sample.push)

    def _extras(self, j: int, periods: int = 1) -> tuple:
        """The study inputs (model, noise) for ``periods`` periods from period ``j``."""
        if not self.study:
            return ()
        est, NOISE = self._extra
        block = NOISE[j:j + periods]
        return (est, block[0]) if periods == 1 else (est, block.ravel())

    def _advance(self, x, z, t_ref, gains, chunked: bool, j: int = 0, phase: int = 0):
        """K periods from (x, z, t_ref) in ``phase``, one row a period: the states after
        each, (K, 2n), (K, n), (K,), and the per-period outputs (K, 3n + 8) (tau, e, q_d,
        events).  ``j`` counts the periods so far (the row of the study's noise)."""
        if chunked:
            K = self.settings.chunk
            X, Z, TR, OUT = self.functions.chunks[phase](x, z, t_ref, gains,
                                                         *self._extras(j, K))
            return X.reshape(K, 2 * self.n), Z.reshape(K, self.n), TR, OUT.reshape(K, -1)
        xn, zn, tau, e, qd, ev = self.functions.periods[phase](
            x, z, t_ref, self.spec.control_period, gains, *self._extras(j))
        return (xn[None, :], zn[None, :], np.array([t_ref + self.spec.control_period]),
                np.r_[tau, e, qd, ev][None, :])

    def _touchdown(self, trace: Trace, x, z, t, t_ref, out, gains, lifted: bool,
                   j: int, ground, forces: StanceContactLog, step: int, phase: int = 0
                   ) -> tuple[Contact | None, str]:
        """Locate the touchdown inside the period, check the stance foot's contact up to
        it, record the pre-impact sample, classify; ``contact.x_plus`` is the state after
        impact and relabelling (eqs. 2.46-2.47, the true model).  ``ground``: the tread's
        height under the swing foot (stairs).  Returns (contact, '') or, when the stance
        foot lifts or slips before the touchdown, (None, the fall's reason)."""
        period = self.period_call(j, phase)
        dt = locate_touchdown(period, x, z, t_ref, self.spec.control_period, gains, ground)
        x_hs, *_, ev = period(x, z, t_ref, dt, gains)
        kind = contact_loss(ev, self.settings)
        if kind:
            return None, self._fall(x, z, t, t_ref, x_hs, ev, gains, j, step, forces,
                                    until=dt, phase=phase)
        forces.add(np.array([t]), ev[None, :])
        foot_x, foot_vy, F, v_old, x_plus, q_d = self._touch(
            x_hs, min(t_ref + dt, self.gait.step_period))
        trace.add(t + dt, x_hs, out[self.rows["tau"]], q_d,
                  np.abs(x_hs[:self.n] - q_d).sum(), t_ref + dt)
        c = classify_contact(t + dt, x_hs, lifted, self.gait.step_length, self.settings,
                             float(foot_x[0]), float(foot_vy[0]), F, float(v_old[0]),
                             gap=ground_gap(ev, ground) if ground is not None else 0.0)
        return replace(c, x_plus=x_plus), ""

    def _result(self, w: Walk, reason: str, wall: float) -> SimResult:
        s, n, strikes, forces, stance_x = (self.settings, self.n, w.strikes, w.forces,
                                           np.array(w.stance_x))
        t, X, tau, q_d, err, t_ref = w.trace.arrays(n)
        res = SimResult(
            t=t, q=X[:, :n], dq=X[:, n:], tau=tau, q_d=q_d, error=err, t_ref=t_ref,
            step_start=np.array(w.step_start), step_times=np.array([c.t for c in strikes]),
            heel_strike_states=np.array([c.x_minus for c in strikes]).reshape(-1, 2 * n),
            steps_completed=len(strikes), fell=bool(reason), fall_reason=reason,
            controller=self.spec.name, uncertainty=self.uncertainty, eta=self.eta,
            wall_time_s=wall, compiled=self.compiled, heel_strikes=tuple(strikes),
            contact=w.contact, stairs=self.stairs, stance_positions=stance_x,
            phase_events=tuple(w.phase_events))
        met = metrics(res, self.spec.control_period, s.exclude_after_switch)
        met["stance_normal_force_min"], met["stance_friction_ratio_max"] = (
            forces.normal_min, forces.ratio_max)
        met["stance_contact"] = {**forces.as_dict(), "friction": s.friction,
                                 "checked_per_period": s.substeps + 1}
        met["stance_foot"] = s.stance_foot
        if self.stairs is not None:
            k = int(self.stairs.stair(stance_x[-1]))
            met["stairs_walked"] = k
            met["height_change"] = k * self.stairs.height
        object.__setattr__(res, "metrics", met)
        return res
