"""Events of a designed step: located on the interval where a check found them, and
handled (a heel strike, a scuff, a bent knee, an impasse: a stop or an injection) — the
half of :class:`~gaitopt.design.step_run.StepRun` that acts when a run finds something.

A *lazy* run (a look-ahead shot) that ends at an impasse leaves it pending: its end is
the root on the cubic Hermite interpolant between the two states around it, within
about 1e-8 s and 1e-8 of the solution's, which is all the look-ahead compares shots by
(where their impasse is, how long their arc is).  A run that is kept — branched from or
adopted — is settled first: its impasse located to ``event_tol`` by an IDAS run and
Newton steps, like every other event.  Most shots are never kept, so most of those
location runs are never made.
"""
from __future__ import annotations

import numpy as np


class StepFailed(Exception):
    """IDAS or an injection failed."""


class StepEvents:
    """Locating and handling events; mixed into :class:`~gaitopt.design.step_run.StepRun`
    (whose state — d, s, policy, t, x, ts, xs, lifted, pending, look_ahead_strategy — it
    uses)."""

    def event(self, candidates: list[str], h: float, x_end: np.ndarray | None = None) -> bool:
        """Locate the earliest candidate event on this interval and handle it; with
        ``x_end`` (the interval's end state from the same IDAS run) on the interpolant
        between the two states, else by IDAS runs.  A lazy run's impasse is left pending
        at the interpolant's root (module docstring)."""
        d = self.d
        if self.lazy and x_end is not None and candidates == ["impasse"]:
            h_ev, x_ev = d.hermite_root(self.x, x_end, h, self._event_function("impasse"))
            if h_ev > 0:
                self.pending = (self.t, self.x, h, x_end)
                return self._handle(h_ev, "impasse", x_ev)
        try:
            located = self._locate_event(self.x, candidates, h, x_end)
        except StepFailed as exc:
            return self.stop("integrator_failure", f"IDAS failed at t = {self.t:.6f} s: {exc}")
        return self._handle(*located)

    def settle(self) -> None:
        """Locate a pending impasse to ``event_tol`` (an IDAS run and Newton steps), as
        :meth:`event` does for every other event; the run's end moves by about 1e-8 s."""
        if self.pending is None:
            return
        t0, x0, h, x_end = self.pending
        self.pending = None
        h_ev, _, x_ev = self._locate_event(x0, ["impasse"], h, x_end)
        self.t, self.x = t0 + h_ev, x_ev
        self.ts[-1], self.xs[-1] = self.t, x_ev.copy()

    def _event_function(self, kind: str):
        """g(x) of an event kind: it crosses 0 upwards at the event."""
        d, thr = self.d, self.policy.monitor_threshold
        return {"impasse": lambda xx: thr - abs(d.event_values(xx)[3]),
                "knee": lambda xx: -d.event_values(xx)[2],
                "ground": lambda xx: -d.event_values(xx)[1]}[kind]

    def _locate_event(self, x0: np.ndarray, candidates: list[str], h: float,
                      x_end: np.ndarray | None) -> tuple[float, str, np.ndarray]:
        """(time from x0, kind, state) of the earliest candidate event on the interval of
        length h from x0; raises StepFailed when IDAS cannot reach it."""
        d, s = self.d, self.s
        tols = {"impasse": s.impasse_tol * self.policy.monitor_threshold}
        if x_end is not None:
            found = [(d.locate_between(x0, x_end, h, self._event_function(c)), c)
                     for c in candidates]
            if all(r is not None for r, _ in found):
                return min(((r[0], c, r[1]) for r, c in found), key=lambda v: v[0])
            d.seed(x0, h, x_end)
        h_ev, kind = sorted((d.locate(x0, h, self._event_function(c), tols.get(c, 0.0)), c)
                            for c in candidates)[0]
        return h_ev, kind, d.integrate(x0, h_ev)

    def _handle(self, h_ev: float, kind: str, x_ev: np.ndarray) -> bool:
        """The event of ``kind`` at h_ev from here (state x_ev): recorded and handled."""
        thr = self.policy.monitor_threshold
        e_ev = self.d.event_values(x_ev)
        if kind == "impasse" and abs(e_ev[3]) > 2 * thr:
            return self.stop("integrator_failure",
                             f"IDAS failed at t = {self.t + h_ev:.6f} s away from an impasse "
                             f"(|m| = {abs(e_ev[3]):.3f})")
        self.record(self.t + h_ev, x_ev)
        if kind == "knee":
            return self.stop("knee_hyperextension",
                             f"swing knee bent backward (q4 < 0) at t = {self.t:.4f} s")
        if kind == "ground":
            return self.ground(e_ev)
        return self.impasse(e_ev)

    def ground(self, e: np.ndarray) -> bool:
        """The swing foot on the ground: a heel strike only ahead of the stance foot."""
        if not self.lifted:
            return self.stop("foot_never_lifts", f"swing foot went into the ground at "
                             f"t = {self.t:.4f} s before lifting")
        if e[0] <= 0:
            return self.stop("foot_scuff", f"swing foot touched the ground behind the stance "
                             f"foot (x_e = {e[0]:.3f} m) at t = {self.t:.4f} s")
        self.heel = self.d.heel_strike(self.t, self.x)
        return self.stop("heel_strike", f"heel strike at t = {self.t:.6f} s, x_e = {e[0]:.4f} m")

    def impasse(self, e: np.ndarray) -> bool:
        """An impasse point: report it (policy none) or inject energy."""
        p, s = self.policy, self.s
        if p.policy == "none":
            return self.stop("impasse", (
                f"impasse point at t = {self.t:.6f} s (|m| = {abs(e[3]):.3g}); the "
                "constant-energy solution ceases to exist; energy must be put in"))
        self.n_impasse += 1
        if self.n_impasse > p.max_injections:
            return self.stop("too_many_injections", f"more than {p.max_injections} impasse "
                             f"points by t = {self.t:.4f} s")
        if p.policy == "fewest":
            return self.look_ahead()
        self.inject("impasse")
        if sum(i.dV for i in self.injections) > s.max_energy_input:
            return self.stop("energy_limit", f"injected energy exceeded {s.max_energy_input} J "
                             f"by t = {self.t:.4f} s")
        return False

    def look_ahead(self) -> bool:
        """``fewest``: from this impasse on, the injections are chosen by the run's
        look-ahead strategy, which shoots the rest of the step
        (:func:`gaitopt.design.lookahead.choose_injections`)."""
        if self.look_ahead_strategy is None:
            raise StepFailed("the fewest policy needs a look-ahead strategy (StepRun's "
                             "look_ahead)")
        chain = self.look_ahead_strategy(self)
        self.adopt(chain[-1])
        self.n_impasse = sum(1 for i in self.injections if i.kind == "impasse")
        return True
