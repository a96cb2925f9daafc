"""Matplotlib figures in the style of the thesis (Figs. 5.1-5.46).

Figures are built with the object-oriented API (``matplotlib.figure.Figure``): no
pyplot state, no ``show()``, no change to global rcParams.  Saving is done by
:func:`gaitopt.io.save_figure`.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from .gait import Gait

JOINT_LABELS = ("q0 stance ankle", "q1 stance knee", "q2 stance hip", "q3 swing hip",
                "q4 swing knee")
COLORS = ("C0", "C1", "C2", "C3", "C4")


def _injection_marks(ax, gait: Gait) -> None:
    for inj in gait.injections:
        ax.axvline(inj.t, color="0.85", lw=0.6, zorder=0)


def joint_profiles(gait: Gait, which: str = "q", title: str = "") -> Figure:
    """Joint angles (``q``, Figs. 5.1/5.3/5.5/5.7) or velocities (``dq``, Figs. 5.2/...)."""
    data = {"q": (gait.q, "angle [rad]"), "dq": (gait.dq, "angular velocity [rad/s]"),
            "tau": (gait.tau, "generalised force [N m]")}[which]
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    _injection_marks(ax, gait)
    for j in range(5):
        ax.plot(gait.t, data[0][:, j], color=COLORS[j], label=JOINT_LABELS[j])
    ax.set_xlabel("time [s]")
    ax.set_ylabel(data[1])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    ax.set_title(title or {"q": "Joint angles", "dq": "Joint velocities",
                           "tau": "Torques"}[which])
    fig.tight_layout()
    return fig


def energy_profile(gait: Gait, title: str = "") -> Figure:
    """Mechanical energy K, P, V over the step with injections marked (Figs. 5.10-5.13)."""
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    ax.plot(gait.t, gait.V, color="k", label="V = K + P")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("mechanical energy V [J]")
    ax2 = ax.twinx()
    ax2.plot(gait.t, gait.K, color="C1", lw=0.8, label="K (right)")
    ax2.set_ylabel("kinetic energy K [J]", color="C1")
    for inj in gait.injections:
        ax.axvline(inj.t, color="C3" if inj.kind == "start" else "0.75", lw=0.6, zorder=0)
    ax.grid(alpha=0.3)
    ax.set_title(title or f"Mechanical energy ({len(gait.injections)} injections, "
                          f"{gait.energy_input:.2f} J in)")
    lines = ax.get_lines()[:1] + ax2.get_lines()[:1]
    ax.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


def energy_comparison(gaits: Sequence[Gait], labels: Sequence[str], title: str = "") -> Figure:
    """Energy profiles of several gaits overlaid, relative to their start (speeds compared)."""
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    for k, (g, lab) in enumerate(zip(gaits, labels)):
        ax.plot(g.t, g.V - g.V[0], color=f"C{k}", label=f"{lab} ({g.energy_input:.1f} J in)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("V(t) - V(0) [J]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "Energy profiles")
    fig.tight_layout()
    return fig


def stick_figure(gait: Gait, joint_positions, frames: int = 12, title: str = "") -> Figure:
    """Stick figure of the step (Fig. 5.9): support leg and torso solid, swing leg dashed."""
    fig = Figure(figsize=(5.5, 5.0))
    ax = fig.add_subplot()
    times = np.linspace(gait.t[0], gait.t[-1], frames)
    idx = np.unique(np.clip(np.searchsorted(gait.t, times), 0, len(gait.t) - 1))
    P = np.array(joint_positions(gait.q[idx].T))          # 2 x (6 * n)
    # column-wise evaluation stacks the 2 x 6 blocks side by side
    P = P.reshape(2, len(idx), 6) if P.shape[1] == 6 * len(idx) else None
    for k, i in enumerate(idx):
        pts = np.array(joint_positions(gait.q[i])) if P is None else P[:, k, :]
        shade = 0.15 + 0.7 * k / max(len(idx) - 1, 1)
        col = (shade * 0.2, shade * 0.4, 0.6 + 0.4 * shade)
        stance = pts[:, [0, 1, 2, 3]]
        swing = pts[:, [2, 4, 5]]
        ax.plot(stance[0], stance[1], "-", color=col, lw=1.4)
        ax.plot(swing[0], swing[1], "--", color=col, lw=1.2)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or "Stick figure (support leg and torso solid, swing leg dashed)")
    fig.tight_layout()
    return fig


def foot_path(gait: Gait, title: str = "") -> Figure:
    fig = Figure(figsize=(7.5, 3.0))
    ax = fig.add_subplot()
    ax.plot(gait.foot[:, 0], gait.foot[:, 1], color="C3")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("swing foot x [m]")
    ax.set_ylabel("height [m]")
    ax.grid(alpha=0.3)
    ax.set_title(title or "Swing-foot path")
    fig.tight_layout()
    return fig


def ground_reaction(gait: Gait, title: str = "") -> Figure:
    """Stance-foot ground reaction (F_x, F_y) over the step."""
    grf = gait.info.get("grf")
    fig = Figure(figsize=(7.5, 3.6))
    ax = fig.add_subplot()
    if grf is not None:
        ax.plot(gait.t, grf[:, 0], label="F_x")
        ax.plot(gait.t, grf[:, 1], label="F_y")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force [N]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "Stance-foot ground reaction")
    fig.tight_layout()
    return fig


def sweep_figure(rows: list[dict], xkey: str, xlabel: str) -> Figure:
    """Cost of transport, step period and energy input against the sweep parameter."""
    fig = Figure(figsize=(10, 3.4))
    ok = [r for r in rows if r["status"] == "solved"]
    x = [r[xkey] for r in ok]
    for i, (key, lab) in enumerate((("cost_of_transport", "cost of transport [-]"),
                                    ("step_period", "step period [s]"),
                                    ("energy_input", "positive work per step [J]"))):
        ax = fig.add_subplot(1, 3, i + 1)
        ax.plot(x, [r[key] for r in ok], "o-")
        bad = [r for r in rows if r["status"] != "solved"]
        if bad:
            ax.plot([r[xkey] for r in bad], [r[key] for r in bad], "x", color="C3",
                    label="not verified")
            ax.legend(fontsize=7)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
