"""The desired trajectory x_D = Lam sin t, for numpy arrays and torch tensors alike.

Kept free of torch imports so that the monitor and the plots do not load torch.
"""
from __future__ import annotations

import numpy as np


def desired_trajectory(t, amplitude: float):
    """(x_D, x_D', x_D'') at times t; tensors stay tensors (their own sin/cos methods)."""
    if hasattr(t, "sin"):
        return amplitude * t.sin(), amplitude * t.cos(), -amplitude * t.sin()
    return amplitude * np.sin(t), amplitude * np.cos(t), -amplitude * np.sin(t)
