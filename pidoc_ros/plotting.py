"""The paper's Figure 3 panels for one trajectory, drawn off-screen.

Figures are built on `matplotlib.figure.Figure` with the Agg canvas, never through pyplot's
global state, so any thread can draw its own figure.
"""
from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .desired import desired_trajectory


def plot_trajectory(path, t, trajectory, x_free, v_free, amplitude: float,
                    loss_history=None, title: str = "") -> None:
    """Phase portraits (desired, controlled, free plant), x(t), x''(t), and the loss curve."""
    x, x_dot, x_ddot = np.asarray(trajectory, dtype=float)
    x_desired, x_dot_desired, x_ddot_desired = desired_trajectory(np.asarray(t), amplitude)
    panels = 4 if loss_history is not None else 3
    fig = Figure(figsize=(4.2 * panels, 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, panels)

    phase = axes[0]
    phase.plot(x_desired, x_dot_desired, "k--", lw=1, label=f"desired {amplitude:g} sin t")
    phase.plot(x_free, v_free, color="tab:gray", lw=0.8, label="free plant")
    phase.plot(x, x_dot, color="tab:red", lw=1, label="controlled (PIDOC)")
    phase.set(xlabel="x (charge)", ylabel="x' (current)", title="phase portrait", aspect="equal")
    phase.legend(loc="upper right", fontsize=7)

    axes[1].plot(t, x_desired, "k--", lw=1, label="desired")
    axes[1].plot(t, x, color="tab:red", lw=1, label="controlled")
    axes[1].set(xlabel="t (s)", ylabel="x", title="x(t)")
    axes[1].legend(loc="upper right", fontsize=7)

    axes[2].plot(t, x_ddot_desired, "k--", lw=1, label="desired")
    axes[2].plot(t, x_ddot, color="tab:red", lw=1, label="controlled")
    axes[2].set(xlabel="t (s)", ylabel="x''", title="x''(t)")
    axes[2].legend(loc="upper right", fontsize=7)

    if loss_history is not None:
        axes[3].semilogy(np.arange(len(loss_history)), loss_history, color="tab:blue", lw=1)
        axes[3].set(xlabel="L-BFGS-B iteration", ylabel="loss", title="training loss")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
