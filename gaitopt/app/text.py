"""Small texts the commands print: numbers with their units, and the reference's contact
warning (no heavy imports at module level: the CLI imports this at start-up)."""
from __future__ import annotations

import sys


def model_units(g: float) -> tuple[str, str, str]:
    """The units a model's masses, lengths and energies print with: SI (" kg", " m",
    " J") unless the model is nondimensional (g = 1, as the simplest walker's)."""
    return ("", "", "") if g == 1.0 else (" kg", " m", " J")


def fixed(value: float, digits: int) -> str:
    """``value`` to ``digits`` decimals, never "-0.000" (a rounded-away negative is 0: a
    knee minimum of -1e-9 rad is not a hyperextension)."""
    return f"{round(value, digits) + 0.0:.{digits}f}"


def warn_reference_contact(gait, settings) -> None:
    """Say (on stderr) when the reference itself asks the stance foot for a pull or for more
    friction than the ground has, so that a walker with a unilateral foot that tracks it
    must lift or slip, and how to walk it anyway.  Said once every input has been checked
    (a user mistake stays one line): before walking in simulate and stability, after the
    results in compare and robustness, whose several closed loops are built one by one."""
    from gaitopt.app.workflows import gait_model
    from gaitopt.control.laws import reference_stance_contact
    if settings.stance_foot != "unilateral":
        return
    c = reference_stance_contact(gait, gait_model(gait))
    if c["normal_force_min"] <= 0:
        why = (f"pulls the stance foot down (normal force {c['normal_force_min']:.1f} N at "
               f"t = {c['normal_force_min_t']:.3f} s into the step)")
    elif c["friction_ratio_max"] > settings.friction:
        why = (f"needs |F_t| / F_n = {c['friction_ratio_max']:.2f} at t = "
               f"{c['friction_ratio_max_t']:.3f} s, more than μ = {settings.friction:g}")
    else:
        return
    print(f"gaitopt: warning: the reference itself {why}: a walker that tracks it with a "
          "unilateral stance foot lifts or slips. Walk it with --pinned-stance (the "
          "thesis's assumption: the foot never leaves nor slides), or use a reference whose "
          "ground reaction stays in the cone (problems/walk-control.toml).", file=sys.stderr)


def warn_reference_summary(summary: dict) -> None:
    """Say (on stderr) where a run's reference met the ground mid-step: a warning (a walker
    that tracks it scuffs), or a note when the swing foot may pass through (no knees)."""
    c = summary.get("reference_ground_contact")
    if c and summary.get("swing_foot") == "passes_through":
        print(f"gaitopt: note: the swing foot passes through the ground mid-step (lowest "
              f"{c['height'] * 1e3:+.2f} mm at t = {c['t']:.3f} s), the convention for legs "
              "without knees; a heel strike is its coming down onto the ground ahead.",
              file=sys.stderr)
    elif c:
        print(f"gaitopt: warning: the reference's swing foot reaches the ground mid-step "
              f"(height {c['height'] * 1e3:+.2f} mm at t = {c['t']:.3f} s); a walker that "
              "tracks it scuffs. Use a reference with clearance (problems/walk-control.toml).",
              file=sys.stderr)
