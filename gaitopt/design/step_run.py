"""One designed step, run by run between events (thesis ch. 3's DAE as events).

:class:`StepRun` holds the state of one integration of the constraint-function DAE
(:class:`~gaitopt.design.dae.GaitDesigner` supplies the IDAS runs, the event values and
the injections through its public methods) and advances it until heel strike or a stop.
What it does at an impasse under the ``fewest`` policy is a strategy passed in
(``look_ahead``: :func:`gaitopt.design.lookahead.choose_injections`), so this module does
not import the look-ahead that drives it.  At every check (8 per output interval) it
watches, in this
order: the impasse (|m| below the policy's threshold, or an IDAS failure, which counts
as past an impasse), swing-knee hyperextension (q4 < 0) and ground contact of the swing
foot after it has lifted; the earliest is located by root finding and handled (heel
strike, scuff, injection, ...).  Without an event, a collapsing hip or a swing foot
flung up ends the step.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from typing import Callable

from gaitopt.core.gait import HeelStrike, Injection
from gaitopt.design.step_events import StepEvents, StepFailed

__all__ = ["StepRun", "StepFailed"]


class StepRun(StepEvents):
    """The mutable state of one designed step; :meth:`run` drives it to its end."""

    def __init__(self, designer, q0: np.ndarray, dq0: np.ndarray, policy, schedule=None,
                 look_ahead: Callable[["StepRun"], list["StepRun"]] | None = None):
        """``designer``: the IDAS runs and event values (a
        :class:`~gaitopt.design.dae.GaitDesigner`); ``schedule``: given injections
        (replay); ``look_ahead``: the ``fewest`` policy's choice of injections from an
        impasse, a chain of branches of this run whose last is adopted."""
        self.d, self.policy, self.s = designer, policy, designer.settings
        self.look_ahead_strategy = look_ahead
        self.schedule = list(schedule or [])       # given injections (replay), by time
        self.stats = {"shots": 0}                  # shared with every branch (look-ahead)
        self.x = np.r_[q0, dq0]
        self.t = 0.0
        self.ts, self.xs = [0.0], [self.x.copy()]
        self.injections: list[Injection] = []
        self.status, self.reason = "max_time", f"no heel strike within {self.s.max_time} s"
        self.heel: HeelStrike | None = None
        self.foot_start = designer.event_values(self.x)[:2]
        self.foot0 = self.foot_start[1]
        # the foot has lifted once it is this high: above its start and above the ground
        # (a foot that starts below the ground has not lifted until it is out of it)
        self.lift_level = max(self.foot0, 0.0) + self.s.lift_height
        self.lifted, self.n_impasse = False, 0
        self.m_last = designer.event_values(self.x)[3]
        self.run_time = self.s.output_step         # seconds (fast)
        self.horizon = self.s.max_time             # the run ends here at the latest [s]
        self.lazy, self.pending = False, None       # see gaitopt.design.step_events

    def record(self, t: float, x: np.ndarray) -> None:
        self.t, self.x = t, x
        self.ts.append(t)
        self.xs.append(x.copy())

    def stop(self, status: str, reason: str) -> bool:
        self.status, self.reason = status, reason
        return True

    def inject(self, kind: str) -> None:
        """A velocity jump of the swing leg (eq. 3.17's direction) set by the policy."""
        self.apply_jump(self.d.injection_jump(self.x[:5], self.x[5:], self.policy, kind), kind)

    def apply_jump(self, jump: np.ndarray, kind: str) -> None:
        """Add ``jump`` to the velocities now, recorded as an injection with its ΔV."""
        d = self.d
        q, dq = self.x[:5], self.x[5:]
        m_before, V_before = d.monitor_value(q, dq), d.energy_value(q, dq)
        x = np.concatenate((q, dq + jump))
        self.injections.append(Injection(
            t=float(self.t), dV=d.energy_value(q, x[5:]) - V_before,
            dq_jump=tuple(jump), kind=kind, monitor_before=m_before,
            monitor_after=d.monitor_value(q, x[5:])))
        self.record(self.t, x)
        self.m_last = self.injections[-1].monitor_after
        # plan the first run from the rate of m right after the jump
        m = abs(self.m_last)
        dm = d.rate(lambda xx: abs(float(d.event_values(xx)[3])), x)
        self.set_run(m, -2 * m * dm)
        # m can fall faster than it starts
        self.run_time = min(self.run_time, 2 * self.s.output_step)

    def branch(self, policy) -> "StepRun":
        """A copy of this run from where it stands, to be advanced with ``policy`` (the
        look-ahead's shots); this run is not changed (but settled)."""
        self.settle()
        other = copy.copy(self)
        other.ts, other.xs, other.injections = list(self.ts), list(self.xs), list(self.injections)
        other.schedule = list(self.schedule)
        other.policy, other.heel = policy, None
        other.status, other.reason = "max_time", f"no heel strike within {self.s.max_time} s"
        return other

    def adopt(self, other: "StepRun") -> None:
        """Continue as ``other`` (a branch of this run), keeping this run's policy."""
        other.settle()
        policy, lazy = self.policy, self.lazy
        self.__dict__.update(other.__dict__)
        self.policy, self.lazy = policy, lazy

    # ------------------------------------------------------------------ run
    def run(self) -> None:
        """Start (injecting at rest or at an impasse), then advance until a stop."""
        if self.schedule:
            self.advance_to_end()
            return
        try:
            ev = self.d.event_values(self.x)
            if (float(self.d.model.kinetic_energy(self.x[:5], self.x[5:])) < 1e-12
                    or abs(ev[3]) < self.policy.monitor_threshold):
                self.inject("start")
        except StepFailed as exc:
            self.status, self.reason = "injection_failed", f"at t = {self.t:.6f} s: {exc}"
            return
        self.advance_to_end()

    def advance_to_end(self) -> None:
        """Advance until heel strike or a stop (failures end the run with a reason)."""
        try:
            while self.t < self.horizon - 1e-12:
                if self.advance():
                    break
        except StepFailed as exc:
            self.status, self.reason = "injection_failed", f"at t = {self.t:.6f} s: {exc}"

    def advance(self) -> bool:
        """Up to the designer's ``max_run`` output intervals by one IDAS run (:meth:`scan`),
        or the short interval to the next scheduled injection; True when the step has ended.

        The run length is planned from the trend of |m| (:meth:`plan_run`), because a run
        that goes past an impasse fails, and a failed IDAS run is costly (about 5-10 ms of
        convergence failures); a run that fails anyway is halved."""
        h = self.s.output_step
        horizon = self.horizon
        if self.schedule:
            if self.schedule[0].t <= self.t + 1e-12:
                inj = self.schedule.pop(0)
                self.apply_jump(np.asarray(inj.dq_jump, float), inj.kind)
                return False
            horizon = min(horizon, self.schedule[0].t)
            if horizon - self.t < h:
                return self.advance_one(horizon - self.t)
        return self.scan(min(self.run_time, self.d.max_run * h, horizon - self.t))

    def scan(self, length: float) -> bool:
        """A run of ``length`` seconds by one IDAS run, with outputs at most an output step
        apart (a power of two of them) and ``sub`` states inside each interval; an event
        found between two of them is located on that short interval (its end state
        already known).  The length is
        planned (:meth:`plan_run`) to end just past the impasse threshold or at most
        ``max_run`` output steps on.  True when the step has ended."""
        d, k = self.d, self.d.sub
        n = max(1, math.ceil(length / self.s.output_step - 1e-9))
        n = 1 << (n - 1).bit_length()           # a power of two: few integrators to build
        hm = length / n                         # the output interval of this run
        hs = hm / k
        try:
            xs = d.integrate_outputs(self.x, hs, n * k)
        except StepFailed:
            if length > 0.01 * self.s.output_step:  # a shorter run, from the same point
                self.run_time = 0.5 * length
                return False
            return self.advance_one()
        es = d.event_values(xs)
        first = self.first_candidate(es, k)
        t0 = self.t
        if self.record_outputs(xs, es, np.arange(k - 1, n * k if first is None else first, k),
                               hm):                                     # outputs before it
            return True
        if first is not None:
            if first > 0:                  # the short interval's start (not a sample)
                self.t, self.x = t0 + first * hs, xs[:, first - 1]
            return self.event(self.candidates(es[first], False), hs, xs[:, first])
        self.plan_run(abs(es[-2][3]), abs(es[-1][3]), hs)
        self.run_time = min(self.run_time, 2 * length,
                            self.ground_cap(es[-2][1], es[-1][1], hs))
        return False

    def ground_cap(self, y_prev: float, y_now: float, dt: float) -> float:
        """Twice the predicted time to touchdown of a descending swing foot (heights y
        ``dt`` apart), plus an output step: a run far past the heel strike may fail."""
        if not (self.lifted and y_now < y_prev and y_now > 0):
            return math.inf
        return 2 * y_now * dt / (y_prev - y_now) + self.s.output_step

    def event_masks(self, es: np.ndarray, lifted) -> tuple[np.ndarray, ...]:
        """Which rows of event values es (one per check) have an impasse (|m| below the
        threshold), a knee bent backward (q4 < 0), the swing foot at the ground after it
        has lifted (or below its start before), given ``lifted`` for each row."""
        thr, y = self.policy.monitor_threshold, es[:, 1]
        return (np.abs(es[:, 3]) < thr, es[:, 2] < 0,
                (y <= 0) & (lifted | (y < self.foot0 - self.s.lift_height)))

    def first_candidate(self, es: np.ndarray, k: int) -> int | None:
        """The index of the first row of event values es (states k per output interval)
        with a candidate event (:meth:`event_masks`), or None."""
        up = es[:, 1] > self.lift_level
        main = np.zeros(len(up), bool)
        main[k - 1::k] = up[k - 1::k]
        # lifted is updated at the outputs: it holds from the state after a lifted output
        lifted = self.lifted | np.concatenate(([False], np.logical_or.accumulate(main)[:-1]))
        impasse, knee, ground = self.event_masks(es, lifted)
        idx = np.flatnonzero(impasse | knee | ground)
        return int(idx[0]) if idx.size else None

    def candidates(self, e1, failed: bool) -> list[str]:
        """The events an interval ending at event values e1 may contain (an IDAS failure
        counts as past an impasse)."""
        if failed:
            return ["impasse"]
        hits = self.event_masks(np.asarray(e1)[None, :], self.lifted)
        return [kind for kind, hit in zip(("impasse", "knee", "ground"), hits) if hit[0]]

    def plan_run(self, m_prev: float, m_now: float, dt: float) -> None:
        """Plan the next run from |m| at two states ``dt`` apart (see :meth:`set_run`)."""
        self.set_run(m_now, (m_prev ** 2 - m_now ** 2) / dt)

    def set_run(self, m: float, rate: float) -> None:
        """``run_time`` from |m| now and rate = -d(m²)/dt: m² is extrapolated linearly (near
        an impasse, a fold of the DAE, m² falls linearly in time; further away the
        extrapolation errs on the short side) to just past the threshold crossing, which the
        checks between outputs then locate, well short of m = 0, where IDAS fails."""
        thr, h = self.policy.monitor_threshold, self.s.output_step
        if not rate > 0:
            self.run_time = self.d.max_run * h
            return
        self.run_time = min(max((m * m - 0.95 * thr * thr) / rate, 1e-3 * h),
                            self.d.max_run * h)

    def advance_one(self, h: float | None = None) -> bool:
        """One output interval (or ``h``); True when the step has ended."""
        s = self.s
        h = min(s.output_step if h is None else h, self.horizon - self.t)
        try:
            x1 = self.d.integrate(self.x, h)
            e1, failed = self.d.event_values(x1), False
        except StepFailed:
            x1, e1, failed = None, None, True
        return self.after_interval(x1, e1, failed, h)

    def after_interval(self, x1, e1, failed: bool, h: float) -> bool:
        """Check one output interval that ends at x1 (event values e1): an event is located
        and handled from the interval's start; otherwise x1 is recorded and the stops are
        checked.  True when the step has ended."""
        candidates = self.candidates(e1, failed)
        if candidates:
            return self.event(candidates, h)
        self.m_last = e1[3]
        self.record(self.t + h, x1)
        if self.stops(e1):
            return True
        self.lifted = self.lifted or e1[1] > self.lift_level
        return False

    def record_outputs(self, xs: np.ndarray, es: np.ndarray, idx: np.ndarray,
                       h: float) -> bool:
        """:meth:`after_interval` for the outputs ``idx`` (columns of xs, rows of event
        values es, ``h`` apart) of one run, none of which has a candidate event: each is
        recorded up to the first that stops the step.  True when the step has ended."""
        if idx.size == 0:
            return False
        bad = np.flatnonzero(np.logical_or(*self.stop_masks(rows := es[idx])))
        last = int(bad[0]) if bad.size else idx.size - 1
        t = self.t
        for i in idx[:last + 1]:         # times summed one by one, as record() does
            t += h
            self.ts.append(t)
            self.xs.append(xs[:, i].copy())
        self.t, self.x, self.m_last = t, xs[:, idx[last]], rows[last, 3]
        if bad.size:
            return self.stops(rows[last])
        self.lifted = self.lifted or bool(np.any(rows[:, 1] > self.lift_level))
        return False

    def stop_masks(self, es: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Which rows of event values es have the hip collapsed, the swing foot flung up."""
        return es[:, 4] < self.s.min_hip_height, es[:, 1] > self.s.max_foot_height

    def stops(self, e1: np.ndarray) -> bool:
        """A collapsing hip or a swing foot flung up (event values e1 now) ends the step."""
        s = self.s
        collapse, flung = self.stop_masks(np.asarray(e1)[None, :])
        if collapse[0]:
            return self.stop("collapse", f"hip dropped below {s.min_hip_height} m at "
                             f"t = {self.t:.4f} s")
        if flung[0]:
            return self.stop("foot_too_high", (
                f"swing foot rose above {s.max_foot_height} m at t = {self.t:.4f} s: the "
                "injections fling the swing leg up instead of carrying it over"))
        return False
