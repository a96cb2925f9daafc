"""A first guess for the multi-domain NLP (:mod:`gaitopt.nlp.cycle`): the legs scissor at
a constant rate over the cycle, the swing knee bends mid-cycle, and the base (the stance
foot) stays put while that foot is on the ground and flies ballistically while no foot is.

In the links' absolute angles θ (stance links and torso from the upward vertical, swing
links from the downward one), the cycle starts with both legs at −α (the rear foot on the
ground behind the hip, as after a touchdown) and ends with both at +α, which the support
exchange maps back onto the start: the guess is periodic in the angles by construction.
Velocities and accelerations are the guess's finite differences; the contact forces share
the weight; the torques are zero.  Ipopt does the rest.
"""
from __future__ import annotations

import numpy as np



def _angles(robot, s: float, alpha: float, knee: float, s_lock: float = 1.0) -> np.ndarray:
    """θ at cycle fraction s: every leg link at −α + 2α s; the swing shank (links past
    the hip) bent back by knee · sin(π s / s_lock) until the swing knee locks at s_lock
    (straight after it); a torso (odd link count) leaning 0.05 rad."""
    n = robot.n
    th = np.full(n, -alpha + 2 * alpha * s)
    t = n % 2
    k = (n - t) // 2
    if t:
        th[k] = 0.05
    for j in range(k + t + 1, n):          # the swing leg's links below its first
        th[j] -= knee * np.sin(np.pi * min(s / s_lock, 1.0))
    return th


def cycle_guess(nlp, speed: float | None = None) -> np.ndarray:
    """The decision vector of the guess for a built :class:`~gaitopt.nlp.cycle.CycleNLP`,
    at ``speed`` (the problem's if None)."""
    spec, robot, fm = nlp.spec, nlp.robot, nlp.model
    alpha, v = spec.guess_swing, spec.speed if speed is None else float(speed)
    if v is None:                 # free (a passive walker): a slow walk, 0.4 √(g l)
        v = 0.4 * np.sqrt(robot.g * robot.leg_length)
    L = spec.step_length or 2 * robot.leg_length * np.sin(alpha)
    T = spec.guess_period or L / v
    shares = np.array([max(d.min_fraction * 1.2, 1.0 / len(spec.domains))
                       for d in spec.domains])
    durations = np.clip(T * shares / shares.sum(), [d.duration[0] for d in spec.domains],
                        [d.duration[1] for d in spec.domains])
    T = durations.sum()
    ends = np.cumsum(durations) / T
    locks = [k for k, d in enumerate(spec.domains) if "swing_knee" in d.locks
             and "swing_knee" not in spec.domains[k - 1].locks]
    s_lock = float(ends[locks[0] - 1]) if locks and locks[0] > 0 else 1.0
    shape = lambda sp: _angles(robot, sp, alpha, 0.6, s_lock)
    N = np.asarray(robot.N, float)
    relabelled, t0 = False, 0.0
    base_lo = np.zeros(2)
    domains, edges = [], []
    for i, d in enumerate(spec.domains):
        lay = nlp.layouts[i]
        t = t0 + durations[i] * lay.point_fractions()
        z = np.zeros((len(t), fm.nf))
        for p, tp in enumerate(t):
            x = N @ shape(tp / T)
            base = _base(robot, d, x, tp, t0, durations[i], base_lo, v, T, shape)
            zp = np.r_[x, base]
            if relabelled:
                zp = np.array(fm.relabel(zp, np.zeros(fm.nf))[0]).ravel()
            z[p] = zp
        if "stance_foot" in d.contacts or "swing_foot" in d.contacts:
            base_lo = z[-1, robot.n:].copy()
        dz = np.gradient(z, t, axis=0)
        ddz = np.gradient(dz, t, axis=0)
        c = len(d.contacts)
        lam = np.tile(np.r_[np.tile([0.0, fm.total_mass * robot.g / max(c, 1)], c),
                            np.zeros(len(d.locks))], (len(t), 1))
        domains.append({"T": durations[i], "z": z, "dz": dz, "ddz": ddz,
                        "u": np.zeros((len(t), nlp.m)),
                        "lam": lam.reshape(len(t), 2 * c + len(d.locks))})
        e = nlp.edge_sym[i]
        edges.append(None if e is None else {
            "dz_plus": dz[-1], "impulse": np.r_[
                np.tile([0.0, 0.2 * fm.total_mass], len(nlp.impact_set(i)[0])),
                np.zeros(len(nlp.impact_set(i)[1]))]})
        relabelled = relabelled or d.relabel
        t0 += durations[i]
    return nlp.pack(domains, edges)


def _base(robot, d, x, t, t0, Td, base_lo, v, T, shape) -> np.ndarray:
    """Where the stance foot is: on the ground at the origin while a foot is down (the
    guess keeps the pre-relabelling labels), on a ballistic arc in flight, carried so that
    the hip moves at the speed v and the landing foot reaches the ground at the end."""
    if d.contacts:
        return np.zeros(2)
    N = np.asarray(robot.N, float)
    hip = np.array(robot.hip(x)).ravel()
    swing_end = np.array(robot.swing_foot(N @ shape((t0 + Td) / T))).ravel()
    tau = (t - t0) / Td
    y = (1 - tau) * base_lo[1] + tau * (-swing_end[1]) + robot.g * (t - t0) * (t0 + Td - t) / 2
    hip_lo = np.array(robot.hip(N @ shape(t0 / T))).ravel()
    return np.array([base_lo[0] + hip_lo[0] + v * (t - t0) - hip[0], y])

