"""The symbolic biped (thesis ch. 2): parameters, kinematics, Lagrangian dynamics, impact.

Lives here: :class:`~.params.BipedParams` (Table 5.1 presets, scaling by e_m, e_I, e_l,
e_d), the geometry and energies of the five links (:mod:`.kinematics`, eqs. 2.1-2.13),
:class:`~.biped.BipedModel` whose every quantity is a named ``casadi.Function`` derived
by AD (eqs. 2.14-2.29), and the 7-DOF flight model, plastic impact and relabelling
(:mod:`.impact`, eqs. 2.30-2.47); any planar chain from a model file (:mod:`.chain_spec`,
:mod:`.chain`), the phases of a step (:mod:`.phases`: McGeer's knee locks), the floating-base model of
any robot with its contact sets (:mod:`.floating`: flight, double support, impacts) and
the one robot interface (:mod:`.robot`).

May import: ``gaitopt.core``.
"""
from gaitopt.model.biped import THESIS_INITIAL_POSTURE, BipedModel
from gaitopt.model.params import BipedParams

__all__ = ["BipedModel", "BipedParams", "THESIS_INITIAL_POSTURE"]
