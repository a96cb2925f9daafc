"""Figures of a cycle of domains: the domains on a time axis with each foot's ground reaction
and height, and a stick figure of the cycle coloured by domain (the flight included).

Feet are named by body, not by role: foot A is the stance foot of the cycle's first
domain; after the support exchange it is the swing foot.
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from gaitopt.nlp.collocation import CollocationLayout

COLOURS = ("#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3")


def leg_points(robot) -> tuple[list[int], list[int]]:
    """The joint points' indices of the stance leg with the torso, and of the swing leg
    from the hip (points run stance foot, ..., hip, [torso top], ..., swing foot; the legs
    are alike, so a chain has a torso when its number of links is odd)."""
    n = robot.n
    t = n % 2
    k = (n - t) // 2
    return list(range(k + 1 + t)), [k] + list(range(k + 1 + t, n + 1))


def cycle_samples(nlp, sol, refine: int = 8) -> list[dict]:
    """Per domain: t (on the cycle's clock), z, the feet (k, 2, 2) and the forces per body
    foot (A, B: tangential, normal; NaN off the ground), on the scheme's interpolant."""
    out, t0, swapped = [], 0.0, False
    for i, (d, v) in enumerate(zip(nlp.spec.domains, sol.values)):
        lay: CollocationLayout = nlp.layouts[i]
        f = lay.interpolate(v["T"], {"q": v["z"], "dq": v["dz"], "ddq": v["ddz"],
                                     "tau": v["u"]}, refine)
        t_pts = v["T"] * lay.point_fractions()
        forces = np.full((len(f["t"]), 2, 2), np.nan)          # (k, body foot, t/n)
        for c, foot in enumerate(d.contacts):
            role = 0 if foot == "stance_foot" else 1
            body = role ^ int(swapped)
            for j in range(2):
                forces[:, body, j] = np.interp(f["t"], t_pts, v["lam"][:, 2 * c + j])
        feet = np.array([np.array(nlp.model.feet(z)) for z in f["q"]])
        if swapped:
            feet = feet[:, :, ::-1]
        out.append({"name": d.name, "t": t0 + f["t"], "z": f["q"], "feet": feet,
                    "forces": forces})
        t0 += v["T"]
        swapped ^= d.relabel
    return out


def phases_figure(nlp, sol, title: str = "") -> Figure:
    """The domains on the time axis; each foot's normal and tangential force; its height."""
    samples = cycle_samples(nlp, sol)
    fig = Figure(figsize=(8, 6.5))
    ax0, ax1, ax2 = fig.subplots(3, 1, sharex=True,
                                 gridspec_kw={"height_ratios": [0.5, 2, 1.4]})
    for k, s in enumerate(samples):
        c = COLOURS[k % len(COLOURS)]
        ax0.axvspan(s["t"][0], s["t"][-1], color=c, alpha=0.5)
        ax0.text(0.5 * (s["t"][0] + s["t"][-1]), 0.5, s["name"], ha="center", va="center")
        for ax in (ax1, ax2):
            ax.axvspan(s["t"][0], s["t"][-1], color=c, alpha=0.08)
    ax0.set_yticks([])
    ax0.set_ylabel("domain")
    for body, style in ((0, "-"), (1, "--")):
        t = np.concatenate([s["t"] for s in samples])
        F = np.concatenate([s["forces"][:, body] for s in samples])
        y = np.concatenate([s["feet"][:, 1, body] for s in samples])
        ax1.plot(t, F[:, 1], "k" + style, label=f"foot {'AB'[body]} normal")
        ax1.plot(t, F[:, 0], "C3" + style, label=f"foot {'AB'[body]} tangential")
        ax2.plot(t, y * 100, "k" + style, label=f"foot {'AB'[body]}")
    ax1.set_ylabel("ground reaction [N]")
    ax1.legend(fontsize=8, ncol=2)
    ax2.set_ylabel("foot height [cm]")
    ax2.set_xlabel("time in the cycle [s]")
    ax2.legend(fontsize=8)
    ax0.set_title(title or f"{nlp.spec.name}: domains, ground reactions, feet")
    fig.tight_layout()
    return fig


def stick_figure(nlp, sol, frames: int = 5, title: str = "") -> Figure:
    """Snapshots of the robot through the cycle, coloured by domain, in the world frame."""
    robot = nlp.robot
    legs = leg_points(robot)
    fig = Figure(figsize=(9, 3.8))
    ax = fig.subplots()
    for k, s in enumerate(cycle_samples(nlp, sol)):
        idx = np.linspace(0, len(s["t"]) - 1, frames).astype(int)
        for j in idx:
            z = s["z"][j]
            P = np.array(robot.joint_positions(z[:robot.n])) + z[robot.n:, None]
            for leg, style in zip(legs, ("-o", "--o")):
                ax.plot(P[0, leg], P[1, leg], style, color=COLOURS[k % len(COLOURS)], ms=2,
                        lw=1.2, alpha=0.85,
                        label=s["name"] if j == idx[0] and style == "-o" else None)
    ax.axhline(0, color="0.4", lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(title or f"{nlp.spec.name}: one cycle")
    fig.tight_layout()
    return fig


def sweep_figure(rows: list[dict], title: str = "") -> Figure:
    """Stride length, flight fraction and the friction needed against speed."""
    fig = Figure(figsize=(8, 3.2))
    axes = fig.subplots(1, 3)
    ok = [r for r in rows if r["status"] == "solved"]
    v = [r["speed"] for r in ok]
    for ax, key, label in zip(axes, ("stride_length", "flight_fraction", "friction_required"),
                              ("stride length [m]", "flight fraction", "friction needed")):
        ax.plot(v, [r[key] for r in ok], "o-")
        ax.set_xlabel("speed [m/s]")
        ax.set_ylabel(label)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def animation_axes(title: str):
    """A stick figure's frame for an animation: (figure, axes, the stance leg's and torso's
    line, the swing leg's line, the caption)."""
    fig = Figure(figsize=(7, 3.2))
    ax = fig.add_subplot()
    ax.axhline(0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_ylim(-0.05, 1.5)
    ax.set_xlabel("x [m]")
    stance, = ax.plot([], [], "-o", color="C0", lw=2, ms=3)
    swing, = ax.plot([], [], "--o", color="C3", lw=2, ms=3)
    label = ax.text(0.02, 0.9, "", transform=ax.transAxes, fontsize=8)
    ax.set_title(title, fontsize=10)
    return fig, ax, stance, swing, label


def cycle_animation(nlp, sol, path, cycles: int = 4, fps: int = 25) -> None:
    """Animated GIF of ``cycles`` cycles in real time (Pillow writer): the robot in the
    world frame, the domain's name on every frame (the flight visible as both feet off
    the ground); each cycle is the first shifted forward by the stride (the support
    exchange makes the next step the mirror of this one, the same joints drawn)."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    robot, stride = nlp.robot, nlp.stride_of(sol.w)
    samples = cycle_samples(nlp, sol, refine=4)
    t = np.concatenate([s["t"] for s in samples])
    z = np.concatenate([s["z"] for s in samples])
    name = sum(([s["name"]] * len(s["t"]) for s in samples), [])
    period = sum(v["T"] for v in sol.values)
    frames = [(c, float(tt)) for c in range(cycles)
              for tt in np.arange(0.0, period, 1.0 / fps)]
    fig, ax, stance, swing, label = animation_axes(f"{nlp.spec.name}: "
                                                   f"{stride / period:.2f} m/s")
    legs = leg_points(robot)

    def draw(frame):
        c, tt = frame
        i = min(int(np.searchsorted(t, tt)), len(t) - 1)
        P = np.array(robot.joint_positions(z[i][:robot.n])) + z[i][robot.n:, None]
        P[0] += c * stride
        stance.set_data(P[0, legs[0]], P[1, legs[0]])
        swing.set_data(P[0, legs[1]], P[1, legs[1]])
        ax.set_xlim(P[0].mean() - 1.5, P[0].mean() + 1.5)
        label.set_text(f"t = {c * period + tt:.2f} s, {name[i]}")
        return stance, swing, label

    FuncAnimation(fig, draw, frames=frames, blit=False).save(str(path),
                                                             writer=PillowWriter(fps=fps))
