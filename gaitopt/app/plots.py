"""Matplotlib figures in the style of the thesis (Figs. 5.1-5.46).

Figures are built with the object-oriented API (``matplotlib.figure.Figure``): no
pyplot state, no ``show()``, no change to global rcParams.  Saving is done by
:func:`gaitopt.app.io.save_figure`.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from gaitopt.core.gait import Gait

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


def power_profile(t: np.ndarray, tau: np.ndarray, dq: np.ndarray, windows: dict,
                  title: str = "") -> Figure:
    """Rate of change of the mechanical energy dV/dt = τ·dq, its positive part shaded, and
    the energy that goes in in every window (``results.energy_input_windows``)."""
    P = np.sum(np.asarray(tau) * np.asarray(dq), axis=1)
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    ax.plot(t, P, color="k", lw=1.0)
    ax.fill_between(t, 0, P, where=P > 0, color="C3", alpha=0.35, lw=0, label="energy in")
    ax.fill_between(t, 0, P, where=P < 0, color="C0", alpha=0.25, lw=0, label="energy out")
    for w in windows["windows"]:
        ax.annotate(f"{w['energy']:.2f} J", ((w["t_start"] + w["t_end"]) / 2, w["peak_power"]),
                    ha="center", va="bottom", fontsize=8)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("dV/dt = τ·dq [W]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"Energy flow: {windows['positive_input']:.2f} J in, "
                          f"{windows['removed']:.2f} J out")
    fig.tight_layout()
    return fig


def least_input_figure(periods, inputs, gains, dae_period: float, dae_input: float) -> Figure:
    """Least positive energy input of the S1-S4 profile against the step period, with the
    net energy gain V(T) - V(0) and the DAE design's input for comparison."""
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    ax.plot(periods, inputs, "o-", color="C3", lw=1.0, label="least positive input (NLP)")
    ax.plot(periods, gains, "x--", color="0.4", lw=0.8, label="net gain V(T) - V(0)")
    ax.plot([dae_period], [dae_input], "s", color="C0", label="DAE injection policy")
    ax.set_xlabel("step period T [s]")
    ax.set_ylabel("energy [J]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Least energy input the thesis's constraints allow, Vp = 1.4502 m/s")
    fig.tight_layout()
    return fig


def line_figure(series, xlabel: str, ylabel: str, title: str,
                size=(7.5, 4.2)) -> Figure:
    """One axes of labelled lines: ``series`` is a list of (x, y, label)."""
    fig = Figure(figsize=size)
    ax = fig.add_subplot()
    for k, (x, y, lab) in enumerate(series):
        ax.plot(x, y, color=f"C{k}", lw=0.9, label=lab)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if series:
        ax.legend(fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    return fig


def energy_comparison(gaits: Sequence[Gait], labels: Sequence[str], title: str = "") -> Figure:
    """Energy profiles of several gaits overlaid, relative to their start (speeds compared)."""
    return line_figure([(g.t, g.V - g.V[0], f"{lab} ({g.energy_input:.1f} J in)")
                        for g, lab in zip(gaits, labels)], "time [s]", "V(t) - V(0) [J]",
                       title or "Energy profiles")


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
    series = [] if grf is None else [(gait.t, grf[:, 0], "F_x"), (gait.t, grf[:, 1], "F_y")]
    return line_figure(series, "time [s]", "force [N]", title or "Stance-foot ground reaction",
                       size=(7.5, 3.6))


def _step_window(sim, first: int, last: int):
    """Sample mask for steps first..last (1-based, inclusive)."""
    bounds = list(sim.step_start) + [len(sim.t)]
    a = bounds[min(first - 1, len(bounds) - 1)]
    b = bounds[min(last, len(bounds) - 1)]
    mask = np.zeros(len(sim.t), bool)
    mask[a:b] = True
    return mask


def tracking_joint(sim, j: int, title: str = "", name: str | None = None) -> Figure:
    """Coordinate j actual vs desired for steps 1-3 and 7-10 (Figs. 5.14-5.18 a/b);
    ``name``: the coordinate's name (default the five-link robot's)."""
    label = name or JOINT_LABELS[j]
    symbol = f"q{j}" if name is None else name
    fig = Figure(figsize=(10, 3.6))
    for k, (a, b) in enumerate(((1, 3), (7, 10))):
        ax = fig.add_subplot(1, 2, k + 1)
        mask = _step_window(sim, a, b)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{symbol} [rad]")
        ax.set_title(f"{label}, steps {a}-{b}", fontsize=9)
        ax.grid(alpha=0.3)
        if mask.any():
            ax.plot(sim.t[mask], sim.q[mask, j], "-", color="C0", label="actual")
            ax.plot(sim.t[mask], sim.q_d[mask, j], ":", color="k", label="desired")
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "not walked", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(title or f"Tracking of {label}", fontsize=10)
    fig.tight_layout()
    return fig


def tracking_error(sims: Sequence, labels: Sequence[str], title: str = "") -> Figure:
    """|e_0| + ... + |e_4| over time (eq. 5.1, Fig. 5.19), several runs overlaid."""
    return line_figure([(s.t, s.error, lab) for s, lab in zip(sims, labels)], "time [s]",
                       "tracking error Σ|e_j| [rad]", title or "Tracking error (eq. 5.1)",
                       size=(10, 3.6))


def torques(sim, title: str = "") -> Figure:
    """Control torques over the run (Figs. 5.20a-5.24a)."""
    fig = Figure(figsize=(10, 6.5))
    first, n = None, sim.tau.shape[1]
    for j in range(n):
        ax = fig.add_subplot(n, 1, j + 1, sharex=first)   # one time axis, labelled below
        first = first or ax
        ax.plot(sim.t, sim.tau[:, j], lw=0.8, color=COLORS[j % len(COLORS)])
        ax.set_ylabel(f"τ{j} [N m]", fontsize=8)
        ax.grid(alpha=0.3)
        if j < n - 1:
            ax.tick_params(labelbottom=False)
    ax.set_xlabel("time [s]")
    fig.suptitle(title or "Control torques", fontsize=10)
    fig.tight_layout()
    return fig


def torques_one_step(sim, step: int = 5, title: str = "") -> Figure:
    """Torques within one step against the time since heel strike (Figs. 5.20b-5.24b)."""
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    mask = _step_window(sim, step, step)
    for j in range(sim.tau.shape[1]):
        ax.plot(sim.t_ref[mask], sim.tau[mask, j], color=COLORS[j % len(COLORS)],
                label=f"τ{j}")
    ax.set_xlabel("time since heel strike [s]")
    ax.set_ylabel("torque [N m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=5)
    ax.set_title(title or f"Torques within step {step}")
    fig.tight_layout()
    return fig


def walk_animation(sim, joint_positions, path, fps: int = 25, label: str = "",
                   window: float = 3.0,
                   legs: tuple = ([0, 1, 2, 3], [2, 4, 5])) -> None:
    """Animated GIF of the controlled walk (Pillow writer), the stance foot advancing at
    every heel strike (and climbing, on stairs: the treads drawn).  The view follows the
    hip in a ``window`` [m] wide (a long walk on one axis would leave the robot a few
    pixels tall); every frame shows the time, the step and ``label`` (the controller).
    ``legs``: the indices into ``joint_positions``' points of the stance leg (with the
    torso) and of the swing leg (default the five-link robot's)."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    fig = Figure(figsize=(7, 3.4))
    ax = fig.add_subplot()
    offsets, lift = np.zeros(len(sim.t)), np.zeros(len(sim.t))
    step_of = np.zeros(len(sim.t), int)
    xs, st = np.asarray(sim.stance_positions, float), sim.stairs
    bounds = list(sim.step_start) + [len(sim.t)]
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        offsets[a:b] = xs[min(k, len(xs) - 1)]
        lift[a:b] = 0.0 if st is None else st.stair(offsets[a]) * st.height
        step_of[a:b] = k + 1
    x0 = float(xs[-1])
    frames = np.arange(0, len(sim.t), max(1, int(round(1.0 / fps / max(np.median(np.diff(sim.t)), 1e-4)))))
    gx = np.linspace(-0.5 * window, x0 + window, 4000)
    if st is None:
        ax.plot(gx, np.zeros_like(gx), "k", lw=0.8)
    else:
        ax.step(gx, st.stair(gx) * st.height, where="post", color="k", lw=0.8)
    ax.set_ylim(min(-0.05, float(lift.min()) - 0.05), 1.3 + max(0.0, float(lift.max())))
    ax.set_aspect("equal")
    ax.set_xlabel("x along the ground [m]")
    ax.set_ylabel("height [m]")
    ax.set_title(f"Controlled walk{': ' + label if label else ''}", fontsize=10)
    stance, = ax.plot([], [], "-", color="C0", lw=2, label="stance leg and torso")
    swing, = ax.plot([], [], "--", color="C3", lw=2, label="swing leg")
    ax.legend(fontsize=7, loc="upper right")
    clock = ax.text(0.02, 0.92, "", transform=ax.transAxes, fontsize=8)
    steps = max(1, sim.steps_completed + (1 if sim.fell else 0))

    def draw(i):
        P = np.array(joint_positions(sim.q[i]))
        P[0] += offsets[i]
        P[1] += lift[i]
        stance.set_data(P[0, legs[0]], P[1, legs[0]])
        swing.set_data(P[0, legs[1]], P[1, legs[1]])
        hip = float(P[0, 2])
        ax.set_xlim(hip - 0.5 * window, hip + 0.5 * window)
        clock.set_text(f"t = {sim.t[i]:.2f} s, step {step_of[i]} of {steps}")
        return stance, swing, clock

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))


def eta_tradeoff(result: dict, etas: Sequence[float], cases: Sequence[str]) -> Figure:
    """Tracking error of sliding mode against η, one row per setting, one column per
    uncertainty case; falls as ✗ at the top, computed torque as a line, the bound-designed
    η as a star, the thesis's CTC and SMC values dashed."""
    names = [n for n in ("like_for_like", "physical")
             if isinstance(result.get(n), dict) and "status" not in result[n]]
    fig = Figure(figsize=(11, 3.3 * max(1, len(names))))
    for i, name in enumerate(names):
        for j, case in enumerate(cases):
            r = result[name][case]
            ax = fig.add_subplot(len(names), len(cases), i * len(cases) + j + 1)
            ok = [(s["eta"], s["mean_tracking_error"]) for s in r["eta_sweep"] if not s["fell"]]
            if ok:
                ax.plot(*zip(*ok), "o-", color="C0", ms=4, lw=1,
                        label=f"SMC, λ = {r['lambda']:g}")
            errs = [e for _, e in ok] + [v for v in (r["ctc"]["mean_tracking_error"],
                                                    r["smc_bound"]["mean_tracking_error"],
                                                    r["thesis"]["ctc"], r["thesis"]["smc"])
                                        if v is not None]
            top = max(errs) * 2 if errs else 1.0
            fell = [s["eta"] for s in r["eta_sweep"] if s["fell"]]
            if fell:
                ax.plot(fell, [top] * len(fell), "x", color="C3", ms=7, mew=2, label="fell")
            if r["ctc"]["mean_tracking_error"] is not None:
                ax.axhline(r["ctc"]["mean_tracking_error"], color="C1", lw=1.2, label="CTC λ = 80")
            else:
                ax.text(0.02, 0.9, "CTC fell", transform=ax.transAxes, color="C1")
            b = r["smc_bound"]
            if b["mean_tracking_error"] is not None:
                ax.plot(max(b["eta"]), b["mean_tracking_error"], "*", color="C2", ms=12,
                        label="η from the bound (max joint)")
            per = [sw["sampling_margin"] / sw["eta"] for sw in r["eta_sweep"] if sw["eta"] > 0]
            if per:
                ax.axvline(2 / per[0], color="0.4", ls=":", lw=1,
                           label="sampling limit (T_f α η λ_max(D̂⁻¹) = 2)")
            ax.axhline(r["thesis"]["ctc"], color="C1", ls="--", lw=0.8, label="thesis CTC")
            ax.axhline(r["thesis"]["smc"], color="C0", ls="--", lw=0.8, label="thesis SMC")
            ax.set_yscale("log")
            ax.set_xlabel("η [N m]")
            ax.set_ylabel("mean tracking error [rad]")
            ax.set_title(f"{name.replace('_', ' ')}, uncertainty {case}", fontsize=9)
            ax.grid(alpha=0.3, which="both")
            if i == 0 and j == 0:
                handles, texts = ax.get_legend_handles_labels()
    fig.tight_layout(rect=(0, 0.1, 1, 1))            # the legend below, off every axes
    if names:
        fig.legend(handles, texts, loc="lower center", ncol=4, fontsize=7, frameon=False)
    return fig


def multipliers_figure(multipliers, title: str = "") -> Figure:
    """Floquet multipliers in the complex plane with the unit circle."""
    fig = Figure(figsize=(4.8, 4.6))
    ax = fig.add_subplot()
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="0.5", lw=1, label="unit circle")
    m = np.asarray(multipliers, complex)
    ax.plot(m.real, m.imag, "x", color="C3", ms=8, mew=2, label="multipliers")
    lim = max(1.1, 1.1 * float(np.abs(m).max()) if len(m) else 1.1)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.axhline(0, color="0.8", lw=0.5)
    ax.axvline(0, color="0.8", lw=0.5)
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def convergence_figure(distances, rho: float, title: str = "") -> Figure:
    """Distance from the fixed point, step by step, of perturbed starts, beside ρ^k."""
    fig = Figure(figsize=(6.5, 4.2))
    ax = fig.add_subplot()
    for k, d in enumerate(distances):
        ax.semilogy(range(len(d)), d, "o-", color=f"C{k}", ms=4, lw=1, label=f"start {k + 1}")
    if distances and distances[0] and rho > 0:
        ks = np.arange(max(len(d) for d in distances))
        d0 = max(d[0] for d in distances)
        ax.semilogy(ks, d0 * rho ** ks, "k--", lw=1, label=f"ρ^k, ρ = {rho:.3g}")
    ax.set_xlabel("step k")
    ax.set_ylabel("|x_k − x*| (max norm)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig
