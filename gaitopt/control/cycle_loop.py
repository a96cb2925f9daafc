"""The hybrid closed loop over a cycle of domains: running (stance, flight) and walking
with double support, under computed torque, sliding mode or HZD control in every domain.

The plant is the true robot's floating-base model (:mod:`gaitopt.model.floating`); in each
domain its constrained dynamics are integrated (:mod:`.domain_period`, compiled C, a
chunk of 64 control periods a call) and the domain's law (:mod:`.domain_law`) tracks that
domain's reference on the estimated model.  The loop watches every guard where it happens
(:mod:`.cycle_events`): a foot touching down, a foot's normal force reaching zero; it
locates the instant by bisection of the period's length, applies the edge's reset (the
plastic impact with the next contact set, or none) and the support exchange, checks that
the transition is physical, and starts the next domain's reference (τ = 0) and a zeroed
sliding-mode integral.  The error a reset leaves (the outputs' y, ẏ at the domain's
start) is blended out over the first :data:`BLEND` of the domain rather than removed by a
torque step (:func:`~gaitopt.control.domain_law.domain_law`): with the thesis's 40 % model
errors the step would pull the landing foot off the ground.

A planned guard that comes early or late is taken where it comes (a touchdown in flight
before the reference's, a lift-off before the stance's end); an event the cycle does not
have (a scuff of the free foot, the front foot lifting in double support, a slip, a pull
at an impact) ends the run as a fall with its reason and step.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from gaitopt.control.cycle_events import (EdgeOutcome, apply_edge, edge_function, first_event,
                                          locate)
from gaitopt.control.domain_law import domain_law, domain_outputs
from gaitopt.control.domain_period import EVENT_NAMES, domain_chunk, domain_period
from gaitopt.control.laws import gain_vector
from gaitopt.control.settings import SimulationSettings
from gaitopt.control.smc_design import uncertainty_corners
from gaitopt.control.spec import ControllerSpec, Uncertainty
from gaitopt.core import codegen
from gaitopt.core.cycle_gait import CycleGait
from gaitopt.core.errors import SpecError
from gaitopt.model.floating import FloatingModel

#: Control periods of a chunk near a domain's planned end.
SHORT_CHUNK = 16
#: The share of a domain over which the error a reset leaves is blended out
#: (:func:`~gaitopt.control.domain_law.domain_law`'s ``blend``).
BLEND = 0.3
#: How much later than its reference a domain's guard may come before the run is a fall
#: (a fraction of the domain's duration, and at least this many seconds).
LATE_FRACTION, LATE_MIN = 0.5, 0.05


@dataclass(frozen=True)
class CycleRun:
    """What one run of the hybrid loop did.

    Attributes:
        t, z, dz, u: samples at every control period's end (floating coordinates, the
            motors' torques of the period); domain: its index per sample; error: Σ|y_j|
            of the domain's outputs at the period's start [rad] (eq. 5.1's 1-norm).
        transitions: per edge taken, {t, from, to, kind, step, ...: the impulses of an
            impact [N s] per foot, the lifting foot's force, the feet's speeds}.
        steps_completed: cycles completed (one cycle = one step of the gait).
        fell, fall_reason, fall_step: a fall, why, and in which step (1-based).
        cycle_starts: the state (z, ż) at every cycle's start, the first one included.
        wall_time_s: the run's wall time.
    """

    t: np.ndarray
    z: np.ndarray
    dz: np.ndarray
    u: np.ndarray
    domain: np.ndarray
    error: np.ndarray
    transitions: tuple
    steps_completed: int
    fell: bool
    fall_reason: str
    fall_step: int | None
    cycle_starts: tuple
    wall_time_s: float
    info: dict = field(default_factory=dict)

    @property
    def simulated_time_s(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    @property
    def realtime_factor(self) -> float | None:
        return self.simulated_time_s / self.wall_time_s if self.wall_time_s > 0 else None

    @property
    def mean_tracking_error(self) -> float | None:
        """Mean Σ|y_j| over the completed cycles' samples (None if none completed)."""
        if not self.steps_completed or not len(self.t):
            return None
        done = self.t <= self.info.get("completed_until", self.t[-1])
        return float(self.error[done].mean()) if done.any() else None


def design_cycle_eta(spec: ControllerSpec, robot, estimated, gait: CycleGait,
                     uncertainty: Uncertainty) -> np.ndarray:
    """η for sliding mode over a cycle (``eta = "auto"``): η_i = safety · max |Δτ_i| +
    floor, Δτ the difference of the pinned inverse dynamics (eq. 2.19) of every corner
    robot of the uncertainty set (:func:`uncertainty_corners`) and of the estimate along
    the reference's stance domains (its coordinates, rates and accelerations); the
    file's numbers when it gives them."""
    given = spec.eta_vector(robot.n)
    if given is not None:
        return np.asarray(given, float)
    n, worst = robot.n, np.zeros(robot.n)
    corners = uncertainty_corners(robot, uncertainty)
    for d in gait.domains:
        if d.contacts != ("stance_foot",):
            continue
        q, dq, ddq = d.z[:, :n].T, d.dz[:, :n].T, d.ddz[:, :n].T
        many = lambda r: np.array(r.inverse_dynamics.map(q.shape[1])(q, dq, ddq))
        tau_est = many(estimated)
        for corner in corners:
            worst = np.maximum(worst, np.abs(many(corner) - tau_est).max(axis=1))
    return spec.eta_safety * worst + spec.eta_floor


class CycleLoop:
    """Controller + plant over a cycle of domains (module docstring); build once, run many
    times.  ``robot``: the true robot (any :class:`~gaitopt.model.robot.Robot`);
    ``gait``: the cycle's reference (:func:`gaitopt.nlp.cycle_export.cycle_gait`)."""

    def __init__(self, robot, spec: ControllerSpec, gait: CycleGait,
                 uncertainty: Uncertainty | None = None,
                 settings: SimulationSettings | None = None, blend: float = BLEND):
        t0 = time.perf_counter()
        if spec.kind not in ("ctc", "smc", "hzd_io"):
            raise SpecError(f"{spec.kind} does not run over a cycle of domains; expected "
                            "ctc, smc or hzd_io", source=spec.source, key="controller.kind")
        bad = [d.name for d in gait.domains if d.guard == "knee_lock" or d.locks]
        if bad:
            raise SpecError(f"domain {bad[0]!r} has knee locks: the closed loop over domains "
                            "takes contacts only (touchdown and lift-off guards)",
                            key="cycle.domain")
        self.robot, self.spec, self.gait = robot, spec, gait
        self.settings = s = settings or SimulationSettings()
        self.uncertainty = u = uncertainty or spec.uncertainty
        self.estimated = est = robot.scaled(u.e_m, u.e_I, u.e_l, u.e_d)
        self.plant, self.model = FloatingModel(robot), FloatingModel(est)
        self.eta = (design_cycle_eta(spec, robot, est, gait, u) if spec.kind == "smc"
                    else None)
        self.gains = gain_vector(spec, self.eta, robot.n)
        self.outputs = [domain_outputs(spec.kind, est, self.model, d) for d in gait.domains]
        self.blend = blend
        laws = [domain_law(spec.kind, est, self.model, d, o, spec.torque_limit,
                           blend * d.duration)
                for d, o in zip(gait.domains, self.outputs)]
        n = robot.n
        torso = float(np.mean(np.concatenate([
            np.array(robot.torso_angle(d.z[:, :n].T)).ravel() for d in gait.domains])))
        # the RK4 step of the walking loop (its 2 ms period over ``substeps``: 1 ms), so a
        # shorter control period does not integrate more finely than walking does
        self.substeps = max(1, int(np.ceil(spec.control_period * s.substeps / 0.002 - 1e-9)))
        periods = [domain_period(robot, self.plant, d, law, o, self.substeps, s.friction, torso)
                   for d, law, o in zip(gait.domains, laws, self.outputs)]
        chunks = [domain_chunk(p, spec.control_period, s.chunk) for p in periods]
        self.short = min(SHORT_CHUNK, s.chunk)
        shorts = [domain_chunk(p, spec.control_period, self.short, "_short") for p in periods]
        self.edges = [edge_function(self.plant, d) for d in gait.domains]
        fns = periods + chunks + self.edges + shorts
        self.compiled = False
        if s.compile and codegen.find_compiler() is not None:
            lib = codegen.compile_functions(fns, "cycle_loop")
            fns = [lib[f.name()] for f in fns]
            self.compiled = fns[0].class_name() == "External"
        nd = len(gait.domains)
        self.period_fns, self.chunk_fns = fns[:nd], fns[nd:2 * nd]
        self._period = [codegen.BufferedCall(f) for f in self.period_fns]
        self._chunk = [codegen.BufferedCall(f) for f in self.chunk_fns]
        # the resets, compiled: public, the cycle map (analysis.cycle_map) steps through them
        self.edge_calls = [codegen.BufferedCall(f) for f in fns[2 * nd:3 * nd]]
        self._short = [codegen.BufferedCall(f) for f in fns[3 * nd:]]
        xs = ca.SX.sym("x", 2 * self.model.nf)
        self.com_x = ca.Function("com_x", [xs], [self.model.com(xs[:self.model.nf])[0]])
        self._com_x = codegen.BufferedCall(self.com_x)
        self.symbolic_periods = periods
        self.build_time_s = time.perf_counter() - t0

    # ------------------------------------------------------------------ run
    def period_call(self, i: int, offset: np.ndarray):
        """Domain i's compiled period with its entry offset bound:
        ``(x, s, tau, dt, gains) -> outputs``."""
        return lambda x, s, tau, dt, gains: self._period[i](x, s, tau, dt, gains, offset)

    def entry_offset(self, i: int, x: np.ndarray) -> np.ndarray:
        """(y, ẏ, θ) at domain i's start in state x: its outputs' errors (zeros without
        blending) and the COM's x by the controller's model (a flight's phase origin)."""
        k = len(self.outputs[i].H)
        theta = (float(np.ravel(self._com_x(x)[0])[0]) if self.outputs[i].phase == "com"
                 else 0.0)
        if self.blend <= 0:
            return np.r_[np.zeros(2 * k), theta]
        out = self._period[i](x, np.zeros(k), 0.0, 0.0, self.gains,
                              np.r_[np.zeros(2 * k), theta])
        return np.r_[out[3], out[5], theta]

    def run(self, steps: int | None = None, start: tuple | None = None) -> CycleRun:
        """Walk or run ``steps`` cycles (default the settings') from ``start`` = (z, ż) at
        the first domain's start (default the reference's); never raises for a fall."""
        steps = self.settings.steps if steps is None else steps
        t_wall = time.perf_counter()
        g, Tf, K = self.gait, self.spec.control_period, self.settings.chunk
        nf = self.plant.nf
        z0, dz0 = (g.start_z, g.start_dz) if start is None else start
        x = np.r_[np.asarray(z0, float), np.asarray(dz0, float)]
        i, tau, t, done = 0, 0.0, 0.0, 0
        s = np.zeros(len(self.outputs[0].H))
        off = self.entry_offset(0, x)
        T, X, U, DOM, ERR = [], [], [], [], []
        transitions, starts = [], [(x[:nf].copy(), x[nf:].copy())]
        fell, reason, completed_until = False, "", 0.0
        m = self.robot.input_matrix.shape[1]
        while done < steps:
            d = g.domains[i]
            k_out = len(self.outputs[i].H)
            # near the domain's planned end, short chunks: less work past the guard
            near = d.duration - tau < (self.settings.chunk - self.short) * Tf
            K = self.short if near else self.settings.chunk
            Xc, Sc, TAUc, OUT = (self._short if near else self._chunk)[i](x, s, tau,
                                                                          self.gains, off)
            Xc, Sc, OUT = (a.reshape(-1, K, order="F") for a in (Xc, Sc, OUT))
            TAUc = TAUc.reshape(1, K)
            ev = OUT[m + k_out:]
            late_at = d.duration + max(LATE_FRACTION * d.duration, LATE_MIN)
            hit = first_event(ev, TAUc.ravel(), self.settings, late_at)
            upto = K if hit is None else hit
            tk = t + Tf * np.arange(1, upto + 1)
            T.append(tk)
            X.append(Xc[:, :upto].T)
            U.append(OUT[:m, :upto].T)
            DOM.append(np.full(upto, i))
            ERR.append(np.abs(OUT[m:m + k_out, :upto]).sum(axis=0))
            if hit is None:
                x, s, tau, t = Xc[:, -1], Sc[:, -1], float(TAUc[0, -1]), float(tk[-1])
                continue
            if upto:
                x, s, tau, t = Xc[:, upto - 1], Sc[:, upto - 1], float(TAUc[0, upto - 1]), \
                    float(tk[-1])
            period = self.period_call(i, off)
            kind, dt = locate(period, x, s, tau, self.gains, Tf, self.settings, late_at)
            if kind != "guard":
                fell, reason = True, _fall_reason(kind, d, t + dt)
                break
            located = period(x, s, tau, dt, self.gains)
            xe = located[0]
            t += dt
            nxt = (i + 1) % len(g.domains)
            out: EdgeOutcome = apply_edge(self.edge_calls[i], d, xe, self.settings.friction,
                                          self.plant.total_mass, located[4][0])
            transitions.append({"t": t, "from": d.name, "to": g.domains[nxt].name,
                                "kind": out.kind, "step": done + 1,
                                "at_sample_instant": dt == 0.0, **out.record})
            T.append(np.array([t]))
            X.append(out.x[None, :])
            U.append(np.zeros((1, m)))
            DOM.append(np.array([nxt]))
            ERR.append(np.array([ERR[-1][-1] if len(ERR[-1]) else 0.0]))
            if not out.ok:
                fell, reason = True, f"{out.reason} at t = {t:.3f} s"
                break
            x, s, tau, i = out.x, np.zeros(len(self.outputs[nxt].H)), 0.0, nxt
            off = self.entry_offset(i, x)
            if i == 0:
                done += 1
                completed_until = t
                starts.append((x[:nf].copy(), x[nf:].copy()))
        cat = lambda parts, w: np.concatenate(parts) if parts else np.zeros((0, w))
        Xa = cat(X, 2 * nf)
        return CycleRun(
            t=np.concatenate(T) if T else np.zeros(0), z=Xa[:, :nf], dz=Xa[:, nf:],
            u=cat(U, m), domain=np.concatenate(DOM) if DOM else np.zeros(0, int),
            error=np.concatenate(ERR) if ERR else np.zeros(0), transitions=tuple(transitions),
            steps_completed=done, fell=fell, fall_reason=reason,
            fall_step=done + 1 if fell else None, cycle_starts=tuple(starts),
            wall_time_s=time.perf_counter() - t_wall,
            info={"completed_until": completed_until})


def _fall_reason(kind: str, d, t: float) -> str:
    what = {"free_foot": "a foot off the ground went below it (a scuff the cycle does not "
                         "plan)",
            "normal": "a contact foot's normal force reached zero (a lift the cycle does "
                      "not plan)",
            "friction": "a contact foot slipped (|F_t| > μ F_n)",
            "hip_height": "the hip dropped too low",
            "torso_angle": "the torso tilted too far",
            "late": f"the {d.guard.replace('_', '-')} did not come",
            "non_finite": "the state became non-finite"}[kind]
    return f"{what} in domain {d.name!r} at t = {t:.3f} s"


__all__ = ["CycleLoop", "CycleRun", "EVENT_NAMES", "design_cycle_eta"]
