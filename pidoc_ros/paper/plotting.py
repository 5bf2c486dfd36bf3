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
