"""Each node's name and parameters, written once: what the nodes declare, what `--help` and
docs/graph.md lists, and what `pidoc-demo` offers as flags. Plain data over the core's settings,
with no rclpy, so that a command reads it before it joins (or forks) anything."""
from __future__ import annotations

import math

from pidoc_ros.core.config import SETTINGS
from pidoc_ros.core.control import LAWS, Gains
from pidoc_ros.core.identification import CHANNELS, ESTIMATORS, RESIDUAL_WEIGHT, SAVGOL_WINDOW
from pidoc_ros.core.settings import Setting

OBJECTIVES = ("pidoc", "identify")
MU_SOURCES = ("parameter", *ESTIMATORS)
# each estimator's key in a pidoc/model message (`graph.MODEL`), by mu_source
MODEL_ESTIMATES = {name: f"mu_{name}" for name in ESTIMATORS}

# the nodes' default names; `-r __node:=...` renames one
SIM_NODE, PIDOC_NODE, MONITOR_NODE = "vdp_sim", "pidoc", "pidoc_monitor"
CONTROLLER_NODE = "vdp_controller"
RECORDER_NODE = "pidoc_record"

SIM_PARAMETERS = [
    SETTINGS["mu"].replace(help="nonlinearity mu of x'' - mu (1 - x^2) x' + x = u"),
    SETTINGS["x0"].replace(help="initial charge x(0)", read_only=True),
    SETTINGS["v0"].replace(help="initial current x'(0)", read_only=True),
    Setting("dt", 0.01, "step of simulated time, s", lower=0.0, lower_open=True,
            read_only=True),
    Setting("real_time_factor", 1.0, "simulated seconds per wall second; 0 = as fast as "
            "possible", lower=0.0),
    Setting("duration", 0.0, "stop stepping after this much simulated time, s; 0 = never",
            lower=0.0, read_only=True),
    SETTINGS["noise"].replace(help="relative (multiplicative) Gaussian noise on the "
                                   "published charge, x (1 + noise N(0, 1)): none where x = 0"),
    Setting("noise_current", 0.0, "relative (multiplicative) Gaussian noise on the published "
            "current, x' (1 + noise_current N(0, 1)): none where x' = 0", lower=0.0),
    Setting("noise_additive", 0.0, "additive Gaussian noise on the published charge, in its "
            "units: x + noise_additive N(0, 1)", lower=0.0),
    Setting("noise_current_additive", 0.0, "additive Gaussian noise on the published "
            "current, in its units: x' + noise_current_additive N(0, 1)", lower=0.0),
    Setting("seed", 0, "seed of the noise", lower=0, read_only=True),
    Setting("wait_for_subscribers", 0, "hold the first step until this many subscribers of "
            "the charge samples have matched", lower=0, read_only=True),
    Setting("force_timeout", 1.0, "wall seconds without a force (or, without lock-step, a "
            "command) after which it returns to 0", lower=0.0, lower_open=True),
    Setting("lockstep", False, "after each sample, wait for the controller's command for it "
            "before the next step, so that a closed-loop result does not depend on CPU load"),
    Setting("lockstep_timeout", 1.0, "wall seconds a lock-step waits for a command; past it "
            "the last command is held and counted as missed", lower=0.0, lower_open=True),
    Setting("force_limit", 1e3, "forces and commands with |u| above this are refused and "
            "counted (no physical drive of the circuit; LSODA fails on 1e300)", lower=0.0,
            lower_open=True),
]

# Samples beyond it are dropped as out_of_range by every node that reads them.
SAMPLE_BOUND = Setting("sample_bound", 1e3, "samples with |x| or |x'| above this are dropped "
                       "and counted (out_of_range): no state of the circuit, and one such "
                       "value makes a whole window diverge", lower=0.0, lower_open=True)

# the pidoc parameters that are settings of the core's PidocConfig, under the same names;
# torch threads and the device hold for the node's whole life (read-only)
PIDOC_CONFIG_PARAMETERS = ("amplitude", "lam", "layers", "neurons", "max_iter", "optimizer",
                           "reduction", "data_scale", "desired_loss", "dtype", "seed", "threads",
                           "device")
PIDOC_FIXED_AT_START = ("threads", "device")
PIDOC_PARAMETERS = [
    *(SETTINGS[name].replace(read_only=name in PIDOC_FIXED_AT_START)
      for name in PIDOC_CONFIG_PARAMETERS),
    Setting("window", 3000, "samples per training window", lower=2),
    Setting("hop", 3000, "samples between the starts of two windows", lower=1),
    Setting("x0", math.nan, "position MSE_I pins the first point to; nan = the window's "
            "first sample", allow_nan=True),
    Setting("warm_start", True, "start each window from the previous window's weights"),
    Setting("wait_for_readers", 0, "hold the trained windows until this many readers of "
            "pidoc/control have matched, so that each gets every window", lower=0),
    Setting("objective", "pidoc", "pidoc: the published method; identify: fit the window "
            "under the plant's equation and learn its mu (docs/identification.md)",
            choices=OBJECTIVES, read_only=True),
    Setting("identify_from", CHANNELS[0], "what identify fits: charge_and_current (both "
            "published channels) or charge (the current treated as unmeasured)",
            choices=CHANNELS),
    Setting("mu_initial", 1.0, "identify: the estimate of mu the first window starts from "
            "(later windows start from the last one, with warm_start)", lower=0.0),
    Setting("residual_weight", RESIDUAL_WEIGHT, "identify: weight of the plant's residual "
            "against the data term (docs/identification.md)", lower=0.0, lower_open=True),
    Setting("savgol_window", SAVGOL_WINDOW, "identify: samples in the Savitzky-Golay filter "
            "of the least-squares estimator (odd, >= 5)", lower=5),
    Setting("estimators", "all", "identify: which estimators run on each window, all or "
            f"some of {', '.join(ESTIMATORS)} separated by commas"),
    Setting("weak_form_support", 0, "identify: the weak form's test functions span this many "
            "samples; 0 = half the charge's dominant period, read off each window", lower=0),
    Setting("output_error_segments", 1, "identify: output error's multiple-shooting "
            "segments, each from a state of its own; 1 = one replay of the whole window",
            lower=1),
    SAMPLE_BOUND,
]

MONITOR_PARAMETERS = [
    Setting("rmse_warn", 0.25, "rmse_x / Lam above which a comparison is WARN", lower=0.0),
    Setting("rmse_error", 1.0, "rmse_x / Lam above which a comparison is ERROR", lower=0.0),
    Setting("output_dir", "", "write window_NNNN.json and .png here; empty = nothing written",
            read_only=True),
    SAMPLE_BOUND,
]

CONTROLLER_PARAMETERS = [
    Setting("law", "feedback_linearization", "the control law (docs/closed_loop.md)",
            choices=tuple(LAWS)),
    Setting("reference", "desired", "desired: amplitude sin t; trajectory: the latest "
            "trajectory on reference_topic", choices=("desired", "trajectory")),
    SETTINGS["amplitude"].replace(help="Lam of the desired reference amplitude sin t"),
    Setting("kp", Gains.kp, "proportional gain on e = r - x", lower=0.0),
    Setting("kd", Gains.kd, "derivative gain on e' = r' - x'", lower=0.0),
    Setting("mu_model", Gains.mu_model, "the model's mu in feedforward and feedback "
            "linearisation", lower=0.0),
    Setting("u_max", Gains.u_max, "saturation |u| <= u_max; 0 = none", lower=0.0),
    Setting("reference_topic", "pidoc/control", "the JointTrajectory followed when "
            "reference = trajectory", read_only=True),
    Setting("mu_source", "parameter", "where mu_model comes from: parameter (mu_model as "
            "set), or an estimator's name: pidoc's latest estimate of it on model_topic, "
            "from the next sample on", choices=MU_SOURCES),
    Setting("model_topic", "pidoc/model", "the identified models read when mu_source is "
            "an estimator", read_only=True),
    Setting("model_mu_limit", 10.0, "estimates of mu above this (or negative, or not "
            "finite) are refused and counted; 10 x pidoc's default mu_initial", lower=0.0,
            lower_open=True),
    Setting("wait_for_model", 0, "with mu_source an estimator: hold the answer to "
            "every this-many-th sample until a new estimate has come (or model_wait_timeout "
            "has passed), so that in lock-step each window's model is in force from the "
            "sample that ends it, whatever the identification takes; 0 = never wait",
            lower=0),
    Setting("model_wait_timeout", 120.0, "wall seconds an answer waits for a model; past it "
            "the model in use answers, counted as model_waits_timed_out", lower=0.0,
            lower_open=True),
    Setting("wait_for_readers", 1, "take samples only once this many readers of vdp/command "
            "have matched (the simulator, and any recorder that needs every command), and "
            "hold the commands, in order, while fewer are", lower=1),
    SAMPLE_BOUND,
]
