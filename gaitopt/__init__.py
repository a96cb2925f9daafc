"""gaitopt: modelling, gait design and robust control of the planar five-link biped.

Glossary (one vocabulary across the package)
-------------------------------------------
q, dq, ddq, tau
    Relative joint angles q0..q4 of the thesis (ch. 2), their rates, accelerations
    and the conjugate generalised forces: q0 = θ1 (stance ankle), q1 stance knee,
    q2 stance hip, q3 swing hip, q4 swing knee.  Knee flexion is q1 > 0, q4 > 0;
    q1 < 0 or q4 < 0 is hyperextension ("knee bent backward").
theta
    Absolute link angles θ1..θ5 (θ1-θ3 clockwise from up, θ4, θ5 counter-clockwise
    from down).
single support
    The continuous phase: stance foot pinned at the origin, swing foot in the air.
heel strike
    The guard: swing-foot height returns to zero while descending.
impact, relabel, transition
    The reset map: plastic impact (eq. 2.46), relabelling of the legs (eq. 2.47),
    and the two composed.
_minus / _plus
    Values just before / just after an impact.
"""
from gaitopt.core.errors import SpecError, SolverError

#: The Python API a user types, by name -> (module, attribute); imported on first use, so
#: ``import gaitopt`` stays light (not even CasADi is imported until a name is used: a
#: Ctrl-C while the command line starts is then caught by gaitopt.__main__.run).
_API = {
    "BipedParams": ("gaitopt.model.params", "BipedParams"),
    "BipedModel": ("gaitopt.model.biped", "BipedModel"),
    "THESIS_INITIAL_POSTURE": ("gaitopt.model.biped", "THESIS_INITIAL_POSTURE"),
    "load_problem": ("gaitopt.app.spec", "load_problem"),
    "load_controller": ("gaitopt.control.spec", "load_controller"),
    "load_robot": ("gaitopt.model.robot", "load_robot"),
    "design_gait": ("gaitopt.design.start_energy", "design_gait"),
    "solve_problem": ("gaitopt.nlp.solve", "solve_problem"),
    "ClosedLoop": ("gaitopt.control.closed_loop", "ClosedLoop"),
    "SimulationSettings": ("gaitopt.control.settings", "SimulationSettings"),
    "Gait": ("gaitopt.core.gait", "Gait"),
}

__all__ = ["SpecError", "SolverError", *_API]
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in _API:
        import importlib
        module, attr = _API[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gaitopt' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_API))
