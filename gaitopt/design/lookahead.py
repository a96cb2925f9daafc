"""The ``fewest`` injection policy: choose each mid-step injection by shooting the rest of
the step (thesis ch. 3's energy inputs, with as few of them as the look-ahead can find).

At an impasse point the constraint functions S1..S4 leave one swing-leg velocity
direction δ free (eq. 3.17's direction: S1'..S4' do not change along it), so an
injection is a jump c·δ and its size ΔE is the only choice; its sign is the one that
moves the swing-leg rows away from parallel (|m| grows).  Every candidate is shot: the
rest of the step is integrated with no further injection (the same IDAS runs, events and
checks as the step itself), and the branch that is kept *is* the step's trajectory.

The rules, at each impasse:

1. **Shoot.** Every candidate below is a shot as described; nothing is estimated.
2. **Finish.** Once the swing foot is ahead of the stance foot, shoot ``lookahead_count``
   energies geometrically spaced in [``lookahead_max_energy``/256,
   ``lookahead_max_energy``], upwards, up to the first that completes (or the first that
   flings the swing foot above ``max_foot_height``: a larger injection flings it higher;
   in the thesis cases no grid ever completed above such a shot).  If one completes
   the step acceptably — a heel strike ahead of the stance foot with a physical impact
   (positive normal impulse, old stance foot lifting off), the swing knee never bent
   backward, the swing foot never in the ground behind the stance foot — take the least
   such ΔE, refined by bisection to
   ``REFINE_TOL``: the least input that ends the step with no further impasse.  (Behind
   the stance foot no shot of the four thesis cases ever reached an admissible heel
   strike, so none is tried there.)
3. **Descend.** Otherwise take the largest ΔE whose arc ends at the next impasse (within
   ``lookahead_horizon`` of the injection; a shot is stopped there) with the
   swing foot ahead of where it is now and on or below the straight line from here to the
   landing point of a repeatable step (the mirror image of the start posture's swing
   foot).  A larger injection makes a longer arc but lifts the swing foot (the swing leg
   carries the energy the rising body needs, eq. 3.5 keeps the total constant), and a
   foot that is too high cannot come down again without more impasses; the line keeps
   the foot on its way down.  The search starts at the previous impasse's ΔE (at the
   first, ``lookahead_max_energy``/16), brackets by factors of ``BRACKET_FACTOR`` and
   bisects ``BOUNDARY_ITERATIONS`` times.
4. **Hug.** When rule 3 is stuck (no ΔE leads on), go back to the latest impasse from
   which hugging the singular set reaches an acceptable heel strike — the least jump that
   restores |m| to ``monitor_target`` (the ``restore_monitor`` jump), with rule 2 at every
   impasse — found by bisection over the impasses of the chain, and continue so.

The search gives up after ``lookahead_max_shots`` shots (the step then fails, saying so).
This is a greedy search with backtracking, not an exhaustive one: it can miss a schedule
with fewer injections, so the number of injections it finds is an upper bound on the
least number.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from gaitopt.core.rootfind import crossing_bracket
from gaitopt.design.step_run import StepFailed, StepRun

REFINE_TOL = 0.01           # relative bracket width of the bisection (rule 2)
BOUNDARY_ITERATIONS = 6     # bisection steps to the largest admissible energy (rule 3)
BRACKET_FACTOR = 1.5        # bracketing steps of rule 3's search
FIRST_RUN_PAST = 1.03       # a shot's first run: this much past its predicted impasse


def acceptable(run: StepRun) -> bool:
    """A branch that ended in an admissible heel strike (the checks of rule 2)."""
    return run.status == "heel_strike" and run.heel is not None and run.heel.physical


class Shooter:
    """Shots from one impasse: ``shoot(ΔE)`` is the branch with that injection, run on to
    its end with no further injection (memoised)."""

    def __init__(self, run: StepRun, prior: dict[float, float] | None = None):
        """``prior``: arcs (energy -> seconds to the next impasse) of the shots from the
        impasse before, to plan first runs from until this impasse has its own."""
        run.settle()
        self.run = run
        self.prior = prior or {}
        self.q, self.dq = run.x[:5].copy(), run.x[5:].copy()
        self.sign = run.d.growth_sign(self.q, self.dq)
        self.none = replace(run.policy, policy="none")
        self.shots: dict[float, StepRun] = {}
        self.foot = run.d.event_values(run.x)[:2]

    def shoot(self, energy: float, horizon: float | None = None) -> StepRun:
        """The branch with the injection ``energy``, run to its end, or for at most
        ``horizon`` seconds after the jump (then its status is "horizon")."""
        known = self.shots.get(energy)
        if known is None or (known.status == "horizon" and horizon is None):
            branch = _launch(self.run, self.none,
                             self.run.d.jump_for_energy(self.q, self.dq, energy, self.sign),
                             self._predicted_arc(energy))
            if horizon is not None and branch.t + horizon < branch.horizon:
                branch.horizon = branch.t + horizon
                branch.advance_to_end()
                branch.horizon = branch.s.max_time      # a kept branch goes on to the end
                if branch.status == "max_time":
                    branch.status = "horizon"
                    branch.reason = f"no event within {horizon} s of the injection"
            else:
                branch.advance_to_end()
            self.shots[energy] = branch
        return self.shots[energy]

    def arcs(self) -> dict[float, float]:
        """energy -> how long its shot ran to the next impasse (the shots that ended at one)."""
        return {E: b.t - self.run.t for E, b in self.shots.items()
                if b.status == "impasse" and E > 0}

    def _predicted_arc(self, energy: float) -> float | None:
        """How long a shot of this energy will run to its impasse: linear in energy between
        the nearest shots below and above that ended at impasses (within a factor 1.5);
        else the nearest one's (or the impasse before's) in proportion to the energy."""
        def near(arcs: dict[float, float]) -> list[tuple[float, float]]:
            return sorted((E, a) for E, a in arcs.items()
                          if abs(math.log(E / energy)) < math.log(1.5))

        own = near(self.arcs())
        below = [a for a in own if a[0] < energy]
        above = [a for a in own if a[0] > energy]
        if below and above:
            (E0, a0), (E1, a1) = below[-1], above[0]
            return a0 + (a1 - a0) * (energy - E0) / (E1 - E0)
        ref = min(own or near(self.prior), key=lambda a: abs(math.log(a[0] / energy)),
                  default=None)
        return ref[1] * energy / ref[0] if ref is not None else None


def _launch(run: StepRun, policy, jump: np.ndarray, arc: float | None) -> StepRun:
    """A shot from where ``run`` stands: a lazy branch (its impasse is located only if it
    is kept) with ``jump`` applied, counted against the budget, its first run planned to
    end just past ``arc`` (the predicted time to the next impasse), not yet advanced."""
    branch = run.branch(policy)
    branch.lazy = True
    _count_shot(branch)
    branch.apply_jump(jump, "impasse")
    if arc is not None:
        branch.run_time = max(branch.run_time, FIRST_RUN_PAST * arc)
    return branch


def _count_shot(branch: StepRun) -> None:
    """Count a shot against the step's budget (``lookahead_max_shots``)."""
    budget = branch.policy.lookahead_max_shots
    if branch.stats["shots"] >= budget:
        raise StepFailed(f"the look-ahead gave up after {budget} shots "
                         "(injection.lookahead_max_shots)")
    branch.stats["shots"] += 1


def _finish(sh: Shooter) -> StepRun | None:
    """Rule 2: the least energy that completes the step acceptably, or None."""
    p = sh.run.policy
    if sh.foot[0] <= 0:
        return None
    grid = p.lookahead_max_energy * np.geomspace(1 / 256, 1.0, p.lookahead_count)
    # the least acceptable grid energy: the grid is shot upwards and stops at the first,
    # or at the first that flings the swing foot up (more energy flings it higher)
    i = None
    for k, E in enumerate(grid):
        shot = sh.shoot(float(E))
        if acceptable(shot):
            i = k
            break
        if shot.status == "foot_too_high":
            return None
    if i is None:
        return None
    hi = float(grid[i])
    if i > 0:
        lo = float(grid[i - 1])
    else:                    # the least grid energy completes: look below it, by fourths
        lo = hi / 4
        while acceptable(sh.shoot(lo)):
            hi, lo = lo, lo / 4
            if hi < 1e-6 * float(grid[0]):
                return sh.shoot(hi)
    while hi - lo > REFINE_TOL * hi:
        mid = math.sqrt(lo * hi)
        if acceptable(sh.shoot(mid)):
            hi = mid
        else:
            lo = mid
    return sh.shoot(hi)


def _descend(sh: Shooter, start: float) -> tuple[StepRun, float] | None:
    """Rule 3: the branch with the largest admissible energy and that energy, or None."""
    d, p = sh.run.d, sh.run.policy
    x_now, y_now = (float(v) for v in sh.foot)
    x_land = -float(sh.run.foot_start[0])
    e_min, e_max = p.lookahead_max_energy / 256, p.lookahead_max_energy

    def margin(energy: float) -> float | None:
        """How far below the line the arc of this energy ends (>= 0: admissible); None
        when it does not end at an impasse ahead of the foot's position now."""
        b = sh.shoot(energy, p.lookahead_horizon)
        if b.status != "impasse":
            return None
        x, y = (float(v) for v in d.event_values(b.x)[:2])
        if x <= x_now:
            return None
        if x >= x_land:
            return 1.0
        return y_now * (x_land - x) / max(x_land - x_now, 1e-9) - y

    def below(energy: float) -> bool:
        m = margin(energy)
        return m is not None and m >= 0

    E = min(max(start, e_min), e_max)
    if below(E):
        lo, hi = E, E * BRACKET_FACTOR
        while hi <= e_max and below(hi):
            lo, hi = hi, hi * BRACKET_FACTOR
        if hi > e_max:
            return sh.shoot(lo), lo
    else:
        lo, hi = E / BRACKET_FACTOR, E
        while lo >= e_min and not below(lo):
            lo, hi = lo / BRACKET_FACTOR, lo
        if lo < e_min:
            return None
    lo = _boundary(margin, lo, hi)
    return sh.shoot(lo), lo


def _boundary(margin, lo: float, hi: float) -> float:
    """The largest admissible energy, to the relative width of ``BOUNDARY_ITERATIONS``
    bisections of a ``BRACKET_FACTOR`` bracket: lo admissible (margin >= 0), hi not.
    Illinois false position on the margin where both ends have one (both arcs end at
    impasses ahead), bisection otherwise (:func:`crossing_bracket`)."""
    def g(E: float) -> float | None:       # >= 0 (or None): not admissible
        m = margin(E)
        return None if m is None else -m if m < 0 else min(-m, -1e-300)

    width = BRACKET_FACTOR ** (0.5 ** BOUNDARY_ITERATIONS) - 1
    return crossing_bracket(g, lo, hi, g(lo), width * lo)[0]


def _hug(run: StepRun, arc: float | None = None) -> StepRun | None:
    """Rule 4's jump (``restore_monitor``), shot to its end; None unless the branch ends at
    an impasse or in an acceptable heel strike.  ``arc``: the predicted time to the next
    impasse, for the first run."""
    d, p = run.d, run.policy
    run.settle()
    try:
        jump = d.injection_jump(run.x[:5], run.x[5:], replace(p, policy="restore_monitor"),
                            "impasse")
    except StepFailed:
        return None
    branch = _launch(run, replace(p, policy="none"), jump, arc)
    branch.advance_to_end()
    return branch if branch.status == "impasse" or acceptable(branch) else None


def _mid_step(run: StepRun) -> int:
    return sum(1 for i in run.injections if i.kind == "impasse")


def _hug_to_end(here: StepRun) -> list[StepRun] | None:
    """Rules 2 and 4 from ``here`` on: the branches to an acceptable heel strike, or None
    when the hug is stuck or needs more than ``max_injections``."""
    chain: list[StepRun] = []
    arcs: list[float] = []     # the hugs' arcs so far: each grows by about the same ratio
    while _mid_step(here) < here.policy.max_injections:
        done = _finish(Shooter(here))
        if done is not None:
            return chain + [done]
        nxt = _hug(here, arcs[-1] * arcs[-1] / arcs[-2] if len(arcs) > 1 else None)
        if nxt is None:
            return None
        arcs.append(nxt.t - here.t)
        chain.append(nxt)
        if acceptable(nxt):
            return chain
        here = nxt
    return None


def choose_injections(run: StepRun) -> list[StepRun]:
    """The branches (finished :class:`StepRun`\\ s, policy ``none``) that the look-ahead
    keeps from the impasse where ``run`` stands, in order: each but the last ends at the
    next impasse, the last in an acceptable heel strike.  Raises StepFailed when no rule
    leads on."""
    p = run.policy
    nodes, energy = [run], p.lookahead_max_energy / 16
    prior: dict[float, float] = {}
    while _mid_step(nodes[-1]) < p.max_injections:
        sh = Shooter(nodes[-1], prior)
        done = _finish(sh)
        if done is not None:
            return nodes[1:] + [done]
        nxt = _descend(sh, energy)
        if nxt is None:
            break
        nodes.append(nxt[0])
        energy, prior = nxt[1], sh.arcs()
    stuck_at = nodes[-1].t
    # rule 4: the latest impasse from which hugging succeeds (bisection; the first impasse
    # is tried last, since hugging from there is the restore_monitor policy itself)
    found: dict[int, list[StepRun] | None] = {}

    def hug_from(j: int) -> list[StepRun] | None:
        if j not in found:
            found[j] = _hug_to_end(nodes[j])
        return found[j]

    lo, hi = 0, len(nodes) - 1
    if hug_from(hi) is not None:
        return nodes[1:hi + 1] + hug_from(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if hug_from(mid) is not None:
            lo = mid
        else:
            hi = mid
    if hug_from(lo) is not None:
        return nodes[1:lo + 1] + hug_from(lo)
    raise StepFailed(f"the look-ahead is stuck at the impasse at t = {stuck_at:.4f} s (no "
                     f"injection up to {p.lookahead_max_energy} J leads on) and hugging the "
                     "singular set from the earlier impasses does not reach a heel strike")
