"""Periodic gaits by direct collocation and Ipopt.

Lives here: the decision-vector layout and collocation schemes (:mod:`.collocation`,
the one place that knows the order of w), per-point derivatives (:mod:`.pointwise`),
the ``[nlp]``/``[sweep]`` sections of a problem file (:mod:`.spec`), the constraint
groups and objective terms (:mod:`.constraints`), the NLP itself (:mod:`.problem`),
the independent verification of a solution (:mod:`.verify`), initial guesses
(:mod:`.guess`) and solving: stages, continuation, sweeps (:mod:`.solve`); gaits as
cycles of domains (running, double support): their problem files (:mod:`.cycle_spec`),
the multi-domain NLP (:mod:`.cycle`), its first guess, checks and solving
(:mod:`.cycle_guess`, :mod:`.cycle_verify`, :mod:`.cycle_solve`).

May import: ``gaitopt.core``, ``gaitopt.model``, ``gaitopt.design``.
"""
from gaitopt.nlp.guess import initial_guess
from gaitopt.nlp.solve import build_nlp, continuation, solve_problem, solve_stages, sweep

__all__ = ["initial_guess", "build_nlp", "continuation", "solve_problem", "solve_stages", "sweep"]
