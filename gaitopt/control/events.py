"""Events of the closed loop: falls, ground contacts of the swing foot, and which contacts
are heel strikes (the guard of the hybrid system, made physical).

Falls end a run cleanly with a reason: non-finite state, the stance foot leaving its
contact (with a unilateral foot: a ``lift`` when its normal force reaches zero, a ``slip``
when the force leaves the friction cone |F_t| <= μ F_n), hip too low, torso tilted past a
limit, no heel strike within twice the reference period — or a ``scuff``.  The contact
force is checked at every RK4 step of every control period (:mod:`.period`), and a lift or
slip is located inside its period (to 1e-9 s) by :func:`locate_contact_loss`.

A *contact* is the swing foot at or below the ground at the end of a control period (for
legs without knees, by the passive-walking convention, only its coming down onto the
ground ahead: :func:`contact_masks`); its time inside the period is located by false
position on ``dt`` (to 1e-9 s).  A contact is
a heel strike only if it is physically one (:func:`classify_contact`):

* the swing foot had lifted off since the step began;
* it is descending;
* it is ahead of the stance foot by at least ``min_step_length_fraction`` of the
  reference's step length;
* the impact is admissible (eq. 2.46 with the 7-DOF flight model): normal impulse > 0,
  impulse inside the friction cone, old stance foot lifting off.

Any other contact is a fall with reason ``scuff`` (time, x, and why it was not a heel
strike); an inadmissible impact is never applied.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitopt.control.period import EVENT_NAMES
from gaitopt.core.rootfind import first_crossing

_E = {name: i for i, name in enumerate(EVENT_NAMES)}


@dataclass(frozen=True)
class Contact:
    """A located touchdown of the swing foot and the verdict on it.

    Attributes:
        t: time since the start of the run [s].
        x_minus: the pre-impact state (q, dq) in relative angles, (10,).
        foot_x: the swing foot's distance ahead of the stance foot [m].
        foot_vy: its vertical velocity [m/s].
        impulse: the impact impulse (tangential, normal) [N s].
        friction_ratio: |tangential| / normal impulse.
        old_stance_foot_vy: the old stance foot's vertical velocity after impact [m/s].
        heel_strike: all conditions hold.
        why: what failed ('' for a heel strike).
        x_plus: the state after impact and relabelling (for a heel strike).
    """

    t: float
    x_minus: np.ndarray
    foot_x: float
    foot_vy: float
    impulse: np.ndarray
    friction_ratio: float
    old_stance_foot_vy: float
    heel_strike: bool
    why: str
    x_plus: np.ndarray | None = None


#: Kinds of fall, by the opening words of :func:`fall_reason` and the run's messages.
FALL_KINDS = {"non-finite state": "non_finite", "stance foot lifted": "lift",
              "stance foot slipped": "slip", "hip too low": "hip_too_low", "torso tilted": "torso_tilted",
              "no heel strike": "no_heel_strike", "scuff": "scuff"}


def fall_kind(reason: str) -> str:
    """The kind of a fall reason ('' for no fall), one of :data:`FALL_KINDS`' values."""
    if not reason:
        return ""
    for opening, kind in FALL_KINDS.items():
        if reason.startswith(opening):
            return kind
    return "other"


def contact_loss_masks(events: np.ndarray, settings) -> tuple[np.ndarray, np.ndarray]:
    """For K periods (events (K, 7)): which of them (lift, slip) see the stance foot's
    normal force reach zero, or its friction ratio exceed μ, at any of the period's RK4
    steps.  Both all False with a pinned stance foot (the thesis's assumption: the
    extremes are still recorded)."""
    if settings.stance_foot != "unilateral":
        none = np.zeros(len(events), bool)
        return none, none
    lift = events[:, _E["normal_force"]] <= 0
    return lift, ~lift & (events[:, _E["friction_ratio"]] > settings.friction)


def fall_masks(x_next: np.ndarray, events: np.ndarray, settings,
               touching: np.ndarray | None = None) -> np.ndarray:
    """For K periods (x_next (K, 10), events (K, 7), one row per period): which of them
    end in a fall other than a scuff (non-finite state, stance foot lifting or slipping,
    hip low, torso tilted).  ``touching``: the periods in which the swing foot reaches the
    ground, whose contact forces count only up to the touchdown (checked there, by
    :func:`contact_loss`).  (NaN compares False, so a non-finite row is caught by the
    first test.)"""
    bad = ~np.isfinite(x_next.sum(axis=1) + events.sum(axis=1))
    lift, slip = contact_loss_masks(events, settings)
    loss = lift | slip
    bad |= loss if touching is None else loss & ~touching
    bad |= events[:, _E["hip_height"]] < settings.min_hip_height
    bad |= np.abs(events[:, _E["torso_angle"]]) > settings.max_torso_tilt
    return bad


def contact_loss(events: np.ndarray, settings) -> str:
    """'lift', 'slip' or '' for one period's events (:func:`contact_loss_masks`)."""
    lift, slip = contact_loss_masks(np.asarray(events, float)[None, :], settings)
    return "lift" if lift[0] else "slip" if slip[0] else ""


def locate_contact_loss(call, x, z, t_ref: float, Tf: float, gains, settings,
                        kind: str) -> float:
    """When inside the first ``Tf`` of the period the stance foot's contact is lost
    (``kind`` 'lift': its normal force reaches zero; 'slip': its friction ratio reaches μ),
    to 1e-9 s.  The period's extremes up to dt include the force at dt itself and only
    instants before it, so they cross the limit where the force first does."""
    if kind == "lift":
        def g(dt):
            return -float(call(x, z, t_ref, dt, gains)[5][_E["normal_force"]])
    else:
        def g(dt):
            return float(call(x, z, t_ref, dt, gains)[5][_E["friction_ratio"]]) - settings.friction
    g0 = g(0.0)
    if g0 >= 0:
        return 0.0
    return first_crossing(g, Tf, g0, 1e-9)


def contact_loss_reason(kind: str, events: np.ndarray, t: float, settings,
                        step: int | None = None) -> str:
    """The fall reason of a lift or slip located at ``t`` (in ``step``, when given);
    ``events`` the period's (its extremes are the values shown)."""
    where = f"at t = {t:.4f} s" + ("" if step is None else f" in step {step}")
    if kind == "lift":
        return (f"stance foot lifted off the ground (normal force {events[_E['normal_force']]:.1f}"
                f" N in that control period) {where}")
    return (f"stance foot slipped (|F_t| / F_n = {events[_E['friction_ratio']]:.2f} > μ = "
            f"{settings.friction:g}) {where}")


def fall_reason(x_next: np.ndarray, events: np.ndarray, t: float, Tf: float,
                settings) -> str:
    """Why the period that starts at ``t`` ends in a fall ('' if it does not); a lift or
    slip is reported at the period's start (the closed loop locates it, see
    :func:`locate_contact_loss`)."""
    hip, torso = (events[_E[k]] for k in ("hip_height", "torso_angle"))
    if not (np.all(np.isfinite(x_next)) and np.all(np.isfinite(events))):
        return f"non-finite state at t = {t:.3f} s"
    loss = contact_loss(events, settings)
    if loss:
        return contact_loss_reason(loss, events, t, settings)
    if hip < settings.min_hip_height:
        return f"hip too low ({hip:.3f} m) at t = {t + Tf:.3f} s"
    if abs(torso) > settings.max_torso_tilt:
        return f"torso tilted {torso:+.2f} rad at t = {t + Tf:.3f} s"
    return ""


def first_stop(t_ref: float, X: np.ndarray, T_ref_after: np.ndarray, events: np.ndarray,
               step_period: float, settings, ground=None, through=None,
               guard_before: float | None = None
               ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """Scan K periods (one row a period, states and reference clock *after* each): the
    index of the first that is late (starts more than twice the reference period into the
    step), falls or ends in a contact (K if none), with the reference clock at each
    period's start and the late and fall masks.  ``ground``: the ground's height under
    the swing foot as a function of its x (stairs; None: level).  ``through``: a swing
    foot that passes through the ground (see :func:`contact_masks`).  ``guard_before``: in
    a phase that a guard ends, the guard's value at the start of the periods scanned (a
    period in which it falls to 0 stops the scan too: :func:`guard_masks`)."""
    starts = np.empty(len(T_ref_after))
    starts[0], starts[1:] = t_ref, T_ref_after[:-1]
    late = starts > 2 * step_period
    touching = contact_masks(events, ground, through)
    if guard_before is not None:
        touching = touching | guard_masks(events, guard_before)
    fall = fall_masks(X, events, settings, touching)
    hit = np.flatnonzero(late | fall | touching)
    return (int(hit[0]) if len(hit) else len(starts)), starts, late, fall


def contact_masks(events: np.ndarray, ground=None, through=None) -> np.ndarray:
    """Which of K periods (events (K, 7)) end with the swing foot at or below the ground
    (``ground(foot_x)``: its height under the foot; None: level).

    ``through = (least, gap_before)``: the swing foot passes through the ground mid-step
    (:attr:`~gaitopt.control.settings.SimulationSettings.swing_foot`); then only a period
    in which the foot comes down onto the ground from above (its height above the ground
    > 0 at the period's start: ``gap_before`` for the first period) at least ``least`` m
    ahead of the stance foot is a contact."""
    y = events[:, _E["foot_y"]]
    gap = y - (0.0 if ground is None else ground(events[:, _E["foot_x"]]))
    touching = gap <= 0
    if through is not None:
        least, gap_before = through
        before = np.r_[gap_before, gap[:-1]]
        touching &= (before > 0) & (events[:, _E["foot_x"]] >= least)
    return touching


def guard_masks(events: np.ndarray, guard_before: float) -> np.ndarray:
    """Which of K periods see the phase's guard (the ``phase_guard`` event: the swing knee's
    flexion) fall from above 0 to 0 or below (``guard_before``: its value at the start of
    the first period)."""
    g = events[:, _E["phase_guard"]]
    return (np.r_[guard_before, g[:-1]] > 0) & (g <= 0)


def locate_guard(call, x, z, t_ref: float, Tf: float, gains) -> float:
    """Time inside the period where the phase's guard reaches 0, to 1e-9 s."""
    return _locate_zero(call, x, z, t_ref, Tf, gains,
                        lambda ev: float(ev[_E["phase_guard"]]))


def _locate_zero(call, x, z, t_ref: float, Tf: float, gains, value) -> float:
    """The first dt in the period where ``value(events)`` falls to 0 (false position, to
    1e-9 s); 0 if it is not above 0 at the period's start."""
    v0 = value(call(x, z, t_ref, 0.0, gains)[5])
    if v0 <= 0:
        return 0.0
    return first_crossing(lambda dt: -value(call(x, z, t_ref, dt, gains)[5]), Tf, -v0, 1e-9)


def ground_gap(events, ground=None) -> float:
    """The swing foot's height above the ground under it, for one period's events."""
    y = float(events[_E["foot_y"]])
    return y if ground is None else y - float(ground(events[_E["foot_x"]]))


def locate_touchdown(call, x, z, t_ref: float, Tf: float, gains, ground=None) -> float:
    """Time inside the period where the swing foot reaches the ground, to 1e-9 s."""
    return _locate_zero(call, x, z, t_ref, Tf, gains, lambda ev: ground_gap(ev, ground))


def classify_contact(t: float, x_minus: np.ndarray, lifted: bool, step_length: float,
                     settings, foot_x: float, foot_vy: float, impulse: np.ndarray,
                     old_foot_vy: float, gap: float = 0.0) -> Contact:
    """Is this touchdown a heel strike?  ``foot_x``, ``foot_vy``, ``impulse`` and
    ``old_foot_vy`` are the touchdown's kinematics and its impact evaluated (not applied)
    with the true model (:func:`gaitopt.control.period.build_touchdown`); ``gap`` the
    foot's height above the tread under it at the located time (not ~0 when the foot met
    a stair's front, where the ground jumps)."""
    F = np.asarray(impulse, float)
    ratio = abs(float(F[0])) / float(F[1]) if F[1] > 0 else float("inf")
    least = settings.min_step_length_fraction * step_length
    why = ""
    if abs(gap) > 1e-6:
        why = f"the swing foot hit the front of a stair at x = {foot_x:.3f} m"
    elif not lifted:
        why = "the swing foot had not lifted off since the step began"
    elif foot_vy >= 0:
        why = f"the swing foot was not descending (vertical velocity {foot_vy:+.3f} m/s)"
    elif foot_x < least:
        why = (f"only {foot_x:.3f} m ahead of the stance foot (a heel strike needs "
               f"{least:.3f} m, {settings.min_step_length_fraction:g} of the reference's "
               f"step length)")
    elif not F[1] > 0:
        why = f"inadmissible impact: normal impulse {F[1]:.3g} N s"
    elif ratio > settings.friction:
        why = (f"inadmissible impact: impulse outside the friction cone "
               f"(|tangential| / normal = {ratio:.2f} > μ = {settings.friction:g})")
    elif old_foot_vy < 0:
        why = (f"inadmissible impact: the old stance foot would be pushed into the ground "
               f"(vertical velocity {old_foot_vy:+.3f} m/s)")
    return Contact(t=t, x_minus=np.array(x_minus, float), foot_x=float(foot_x),
                   foot_vy=float(foot_vy), impulse=F, friction_ratio=ratio,
                   old_stance_foot_vy=float(old_foot_vy), heel_strike=not why, why=why)
