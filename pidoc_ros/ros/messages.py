"""Arrays to and from the graph's messages (layouts in `graph`); no numerics beyond that.

Samples, their truth and commands (sensor_msgs/JointState) go as serialized bytes, written and
read by `online.wire` rather than rclpy's message classes: what they cost was most of what
the lock-step loop added to a bare round trip. Typed readers (`ros2 topic echo`) read them
as usual, and the nodes read what any other publisher sends."""
from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pidoc_ros.online.samples import (
    NANO,
    Sample,
    read_command,
    read_reference,
    read_sample,
    to_nanoseconds,
)
from pidoc_ros.online.trajectories import Trajectory, read_trajectory
from pidoc_ros.online.wire import JointStates, decode_joint_state, encode_joint_state

from .graph import JOINT, MODEL_ESTIMATES, WINDOW_FRAME_PREFIX


def stamp_parts(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) of the stamp of a time in seconds."""
    return divmod(to_nanoseconds(seconds), NANO)


def to_time(seconds: float) -> Time:
    sec, nanosec = stamp_parts(seconds)
    return Time(sec=sec, nanosec=nanosec)


def to_duration(seconds: float) -> Duration:
    sec, nanosec = stamp_parts(seconds)
    return Duration(sec=sec, nanosec=nanosec)


def nanoseconds(stamp) -> int:
    """A Time as integer nanoseconds: an exact key for matching stamps."""
    return stamp.sec * NANO + stamp.nanosec


def seconds(stamp) -> float:
    """A Time or Duration as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def joint_state_msg(sec: int, nanosec: int, position: tuple, velocity: tuple,
                    effort: tuple) -> bytes:
    """A serialized JointState of the graph's joint (vdp/charge, vdp/truth, vdp/command):
    what its publishers publish."""
    return encode_joint_state(JointStates(sec, nanosec, "", (JOINT,), position, velocity,
                                          effort))


def subscribe_joint_states(node, topic: str, callback, qos):
    """A raw subscription to a JointState topic whose callback gets each message decoded
    (`online.wire`). Bytes that are not a JointState's CDR are dropped unseen, as rmw drops
    what it cannot deserialise for a typed subscription."""
    def on_bytes(data: bytes) -> None:
        try:
            msg = decode_joint_state(data)
        except ValueError:
            return
        callback(msg)
    return node.create_subscription(JointState, topic, on_bytes, qos, raw=True)


def sample_from(msg: JointStates, bound: float) -> Sample | str:
    """A vdp/charge JointState as a Sample, or the reason it is dropped."""
    return read_sample(msg.sec, msg.nanosec, msg.name, msg.position, msg.velocity,
                       msg.effort, joint=JOINT, bound=bound)


def command_from(msg: JointStates, limit: float) -> float | str:
    """A vdp/command JointState's force, or the reason it is refused."""
    return read_command(msg.sec, msg.nanosec, msg.name, msg.effort, joint=JOINT, limit=limit)


def reference_from(msg: JointStates) -> Sample | str:
    """A vdp/command JointState's stamp and the reference it followed, or why it is dropped."""
    return read_reference(msg.sec, msg.nanosec, msg.name, msg.position, joint=JOINT)


def trajectory_msg(t: np.ndarray, trajectory: np.ndarray,
                   window: int | None = None) -> JointTrajectory:
    """One point per sample time; stamp = the first sample, time_from_start = t - t[0];
    frame_id names the window, if given."""
    x, x_dot, x_ddot = (np.asarray(row, dtype=float).tolist() for row in trajectory)
    msg = JointTrajectory(joint_names=[JOINT])
    msg.header.stamp = to_time(float(t[0]))
    msg.header.frame_id = "" if window is None else f"{WINDOW_FRAME_PREFIX}{window}"
    offsets = (np.asarray(t, dtype=float) - t[0]).tolist()
    msg.points = [JointTrajectoryPoint(positions=[p], velocities=[v], accelerations=[a],
                                       time_from_start=to_duration(dt))
                  for p, v, a, dt in zip(x, x_dot, x_ddot, offsets)]
    return msg


def window_number(msg: JointTrajectory) -> int | None:
    """The window number pidoc put in the trajectory's frame_id, if any."""
    frame = msg.header.frame_id
    number = frame.removeprefix(WINDOW_FRAME_PREFIX)
    return int(number) if frame.startswith(WINDOW_FRAME_PREFIX) and number.isdigit() else None


def trajectory_from(msg: JointTrajectory) -> Trajectory | str:
    """A trajectory in the layout of `trajectory_msg`, or the reason it is refused."""
    points = msg.points
    return read_trajectory((msg.header.stamp.sec, msg.header.stamp.nanosec),
                           [(p.time_from_start.sec, p.time_from_start.nanosec) for p in points],
                           msg.joint_names, [p.positions for p in points],
                           [p.velocities for p in points], [p.accelerations for p in points],
                           joint=JOINT)


def model_msg(status_name: str, window: int, t: np.ndarray, identify_from: str,
              estimates: dict, pending: tuple[str, ...]) -> DiagnosticArray:
    """pidoc/model for one window: stamped and numbered as its trajectories are, the figures of
    each estimator known so far (`estimates`: name -> Estimate, or why it gave none) and the
    names of those still to come; estimates written exactly, so that a controller reads the
    value that was computed."""
    values = {"window": window, "window_start_s": float(t[0]), "window_end_s": float(t[-1]),
              "samples": int(len(t)), "identify_from": identify_from,
              "estimators_pending": ",".join(pending)}
    for source, estimate in estimates.items():
        key = MODEL_ESTIMATES[source]
        if isinstance(estimate, str):
            values.update({key: "nan", f"{key}_stop_reason": estimate})
            continue
        values.update({key: repr(estimate.mu),
                       f"{key}_residual_rms": repr(estimate.residual_rms),
                       f"{key}_standard_error": repr(estimate.standard_error),
                       f"{key}_stop_reason": estimate.stop_reason,
                       f"{key}_seconds": f"{estimate.seconds:.3f}"})
    message = ", ".join(f"{MODEL_ESTIMATES[s]} = {values[MODEL_ESTIMATES[s]]}" for s in estimates)
    if pending:
        message += f" ({', '.join(pending)} to come)"
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name=status_name, hardware_id=JOINT,
                              message=message,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = to_time(float(t[0]))
    msg.header.frame_id = f"{WINDOW_FRAME_PREFIX}{window}"
    return msg


def model_estimate(msg: DiagnosticArray, source: str) -> float | str | None:
    """The estimate of mu from `source` (an estimator's name) in a pidoc/model message, why it
    is none (not_a_number), or None where the message does not carry it (yet)."""
    key = MODEL_ESTIMATES[source]
    for status in msg.status:
        for pair in status.values:
            if pair.key == key:
                try:
                    return float(pair.value)
                except ValueError:
                    return "not_a_number"
    return None
