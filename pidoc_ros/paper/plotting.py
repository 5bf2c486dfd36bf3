"""The paper's Figure 3 panels for one trajectory, drawn off-screen.

Figures are built on `matplotlib.figure.Figure` with the Agg canvas, never through pyplot's
global state, so any thread can draw its own figure.
"""
from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pidoc_ros.core.desired import desired_trajectory


def draw_trajectory(axes, t, trajectory, x_free, v_free, amplitude: float,
                    loss_history=None, label: str = "") -> None:
    """Into 3 axes (4 with a loss history): phase portraits, x(t), x''(t), the loss curve."""
    x, x_dot, x_ddot = np.asarray(trajectory, dtype=float)
    x_desired, x_dot_desired, x_ddot_desired = desired_trajectory(np.asarray(t), amplitude)
    prefix = f"{label}: " if label else ""

    phase = axes[0]
    phase.plot(x_desired, x_dot_desired, "k--", lw=1, label=f"desired {amplitude:g} sin t")
    phase.plot(x_free, v_free, color="tab:gray", lw=0.8, label="free plant")
    phase.plot(x, x_dot, color="tab:red", lw=1, label="controlled (PIDOC)")
    phase.set(xlabel="x (charge)", ylabel="x' (current)", title=prefix + "phase portrait")
    phase.set_aspect("equal", adjustable="datalim")
    phase.legend(loc="upper right", fontsize=6)

    for ax, desired, actual, name in ((axes[1], x_desired, x, "x"),
                                      (axes[2], x_ddot_desired, x_ddot, "x''")):
        ax.plot(t, desired, "k--", lw=1, label="desired")
        ax.plot(t, actual, color="tab:red", lw=1, label="controlled")
        ax.set(xlabel="t (s)", ylabel=name, title=f"{prefix}{name}(t)")
        ax.legend(loc="upper right", fontsize=6)

    if loss_history is not None:
        axes[3].semilogy(np.arange(len(loss_history)), loss_history, color="tab:blue", lw=1)
        axes[3].set(xlabel="L-BFGS-B iteration", ylabel="loss", title=prefix + "training loss")


def new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_trajectory(path, t, trajectory, x_free, v_free, amplitude: float,
                    loss_history=None, title: str = "") -> None:
    """One run's Figure 3 panels (and its loss curve) in one PNG."""
    panels = 3 if loss_history is None else 4
    fig = new_figure(4.2 * panels, 4.0)
    draw_trajectory(fig.subplots(1, panels), t, trajectory, x_free, v_free, amplitude,
                    loss_history)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)


def _desired_circle(ax, amplitude: float) -> None:
    """x_D = amplitude sin t in the phase plane: the circle of radius amplitude."""
    angle = np.linspace(0.0, 2.0 * np.pi, 400)
    ax.plot(amplitude * np.sin(angle), amplitude * np.cos(angle), "k--", lw=1,
            label=f"desired {amplitude:g} sin t")


def plot_episodes(path, episodes, amplitude: float, title: str = "") -> None:
    """The closed loop, one line per episode (label, t, x, x', u): the plant's phase portrait
    over the desired circle, x(t) against amplitude sin t, and the force u(t)."""
    fig = new_figure(14.0, 4.2)
    phase, position, force = fig.subplots(1, 3)
    _desired_circle(phase, amplitude)
    longest = max(episodes, key=lambda episode: episode[1][-1])[1]
    position.plot(longest, amplitude * np.sin(longest), "k--", lw=1, label="desired")
    for label, t, x, x_dot, effort in episodes:
        phase.plot(x, x_dot, lw=0.9, label=label)
        position.plot(t, x, lw=0.9, label=label)
        force.plot(t, effort, lw=0.9, label=label)
    phase.set(xlabel="x (charge)", ylabel="x' (current)", title="plant phase portrait")
    phase.set_aspect("equal", adjustable="datalim")
    position.set(xlabel="t (s)", ylabel="x", title="plant x(t)")
    force.set(xlabel="t (s)", ylabel="u", title="applied force u(t)")
    for ax in (phase, position, force):
        ax.legend(loc="upper right", fontsize=6)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)


def plot_comparison(path, traces, rmse_by_row, amplitude: float) -> None:
    """`traces`: (label, t, x, x') of the rows drawn in full; `rmse_by_row`: (label, plant
    RMSE / amplitude) of every row. The plant's error |x - amplitude sin t| on a log scale,
    its phase portraits, and the RMSE of every row."""
    fig = new_figure(16.0, 5.0)
    error, phase, bars = fig.subplots(1, 3, width_ratios=(1.0, 1.0, 1.2))
    _desired_circle(phase, amplitude)
    for label, t, x, x_dot in traces:
        error.semilogy(t, np.maximum(np.abs(x - amplitude * np.sin(t)), 1e-6), lw=0.8,
                       label=label)
        phase.plot(x, x_dot, lw=0.8, label=label)
    error.axvline(2.0 * np.pi, color="k", lw=0.5, ls=":")
    error.set(xlabel="t (s)", ylabel="|x - Lam sin t|", title="plant error (measured after the "
              "dotted line)")
    phase.set(xlabel="x", ylabel="x'", title="plant phase portrait")
    phase.set_aspect("equal", adjustable="datalim")
    for ax in (error, phase):
        ax.legend(loc="lower right", fontsize=6)
    labels, values = zip(*rmse_by_row)
    positions = np.arange(len(labels))
    bars.barh(positions, np.asarray(values, dtype=float) * 100.0, color="tab:blue")
    bars.set_yticks(positions, labels, fontsize=6)
    bars.invert_yaxis()
    bars.set_xscale("log")
    bars.set(xlabel="plant RMSE against Lam sin t over t >= 2 pi (% of Lam)",
             title="every row")
    fig.savefig(path, dpi=110)
