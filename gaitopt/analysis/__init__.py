"""Questions asked of a gait and its closed loop: will it walk, and how robustly?

The home of orbital stability (the one step-to-step map of every closed loop, its fixed
point and Floquet multipliers), of passive walking (limit cycles: that map's fixed points
under zero torque) and of robustness studies (Monte Carlo over parameter distributions and
pushes), and of the cycle of domains' map (:mod:`.cycle_map`: running and double
support, sensitivities through every guard and reset).  They take the Functions of ``control`` and ``model``; neither writes files.

May import: ``gaitopt.core``, ``gaitopt.model``, ``gaitopt.design``, ``gaitopt.nlp``,
``gaitopt.control``.
"""
