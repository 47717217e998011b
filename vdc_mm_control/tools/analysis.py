"""
Read a run's bag back and compute its tracking metrics (what ``metrics.json`` reports).

The actual end effector is the simulator's ground truth (``/ground_truth/end_effector``: the
physics' tool point at each published instant). The desired one is the controller's
``/vdc_controller/end_effector/desired`` (the plan's tool point), stamped with the controller's
time; it is interpolated linearly to the ground truth's instants (the two differ by the arm's
sample latency when the simulator models the loop timing; the trajectory is smooth, so the
interpolation error is of the order a dt^2 / 8, ~1e-6 m here).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Set, Tuple

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores


_TOPICS = ('/joint_states', '/ground_truth/odom', '/ground_truth/end_effector', '/odom',
           '/vdc_controller/end_effector/desired',
           '/vdc_controller/end_effector/actual', '/vdc_controller/commanded_efforts',
           '/vdc_controller/tracking_error', '/vdc_controller/parameter_estimates')


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


@dataclass
class RunData:
    """Time series of one run, keyed by header stamp [ns]."""

    joint_stamps: Set[int] = field(default_factory=set)      # of the /joint_states messages
    ee_truth: Dict[int, np.ndarray] = field(default_factory=dict)
    ground_truth: Dict[int, np.ndarray] = field(default_factory=dict)   # platform position [m]
    odom: Dict[int, np.ndarray] = field(default_factory=dict)
    ee_desired: Dict[int, np.ndarray] = field(default_factory=dict)
    ee_actual_odom: Dict[int, np.ndarray] = field(default_factory=dict)
    effort_names: List[str] = field(default_factory=list)
    efforts: Dict[int, np.ndarray] = field(default_factory=dict)
    tracking_error: Dict[int, np.ndarray] = field(default_factory=dict)
    estimates: Dict[int, np.ndarray] = field(default_factory=dict)
    estimate_labels: List[str] = field(default_factory=list)
    counts: Dict[str, int] = field(default_factory=dict)


def read_run(bag_path: str) -> RunData:
    """Read the topics the metrics need from a rosbag2 folder."""
    data = RunData()
    store = get_typestore(Stores.ROS2_JAZZY)
    est_i = 0
    with AnyReader([__import__('pathlib').Path(bag_path)], default_typestore=store) as reader:
        for conn in reader.connections:
            data.counts[conn.topic] = conn.msgcount
        wanted = [c for c in reader.connections if c.topic in _TOPICS]
        for conn, _t, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            topic = conn.topic
            if topic == '/joint_states':
                data.joint_stamps.add(_stamp_ns(msg.header))   # the distinct sample stamps
            elif topic == '/ground_truth/end_effector':
                data.ee_truth[_stamp_ns(msg.header)] = np.array(
                    [msg.point.x, msg.point.y, msg.point.z])
            elif topic in ('/ground_truth/odom', '/odom'):
                p = msg.pose.pose.position
                target = data.ground_truth if topic == '/ground_truth/odom' else data.odom
                target[_stamp_ns(msg.header)] = np.array([p.x, p.y, p.z])
            elif topic == '/vdc_controller/end_effector/desired':
                data.ee_desired[_stamp_ns(msg.header)] = np.array(
                    [msg.point.x, msg.point.y, msg.point.z])
            elif topic == '/vdc_controller/end_effector/actual':
                data.ee_actual_odom[_stamp_ns(msg.header)] = np.array(
                    [msg.point.x, msg.point.y, msg.point.z])
            elif topic == '/vdc_controller/commanded_efforts':
                data.effort_names = list(msg.name)
                data.efforts[_stamp_ns(msg.header)] = np.array(msg.effort)
            elif topic == '/vdc_controller/tracking_error':
                data.tracking_error[_stamp_ns(msg.header)] = np.array(msg.position)
            elif topic == '/vdc_controller/parameter_estimates':
                if not data.estimate_labels:
                    data.estimate_labels = [d.label for d in msg.layout.dim]
                data.estimates[est_i] = np.array(msg.data)
                est_i += 1
    return data


@dataclass
class Series:
    """Aligned arrays for plotting and metrics (time in s from the trajectory start)."""

    t: np.ndarray
    ee_desired: np.ndarray
    ee_actual: np.ndarray
    ee_actual_odom: np.ndarray
    effort_t: np.ndarray
    efforts: np.ndarray
    effort_names: List[str]
    error_t: np.ndarray
    joint_errors: np.ndarray


def _interpolate(series: Dict[int, np.ndarray], at: np.ndarray) -> np.ndarray:
    """Return ``series`` (stamp [ns] -> 3-vector) linearly interpolated at the stamps ``at``."""
    keys = np.array(sorted(series), dtype=np.int64)
    values = np.array([series[k] for k in keys])
    x = (keys - keys[0]) * 1e-9
    xa = (np.asarray(at, dtype=np.int64) - keys[0]) * 1e-9
    return np.column_stack([np.interp(xa, x, values[:, i]) for i in range(values.shape[1])])


def _window(data: RunData, window: Optional[float]) -> Tuple[int, int]:
    """Return the evaluated stamps [ns]: the controller's first step to ``window`` [s] later."""
    desired_stamps = sorted(data.ee_desired)
    t0, t_last = desired_stamps[0], desired_stamps[-1]
    return t0, min(t0 + int(round(window * 1e9)) if window is not None else t_last, t_last)


def align(data: RunData, window: Optional[float] = None) -> Series:
    """
    Put the desired and the true tool point on the ground truth's instants.

    Time 0 is the controller's first step (its first desired tool point); with ``window`` [s] only
    instants up to that time are kept (a run is evaluated over its trajectory plus a fixed
    settling time, however long it ran).
    """
    if not data.ee_desired:
        raise ValueError('no /vdc_controller/end_effector/desired: did the controller run?')
    if not data.ee_truth:
        raise ValueError('no /ground_truth/end_effector in the bag (pybullet_sim '
                         'publish_ground_truth_ee)')
    t0, t_end = _window(data, window)
    stamps = np.array([s for s in sorted(data.ee_truth) if t0 <= s <= t_end], dtype=np.int64)
    if stamps.size == 0:
        raise ValueError('no ground-truth tool points during the controlled run')
    des = _interpolate(data.ee_desired, stamps)
    act = np.array([data.ee_truth[s] for s in stamps])
    if data.ee_actual_odom:
        act_odom = _interpolate(data.ee_actual_odom, stamps)
    else:
        act_odom = np.full_like(act, np.nan)
    et = sorted(s for s in data.efforts if t0 <= s <= t_end)
    tt = sorted(s for s in data.tracking_error if t0 <= s <= t_end)
    return Series(
        t=(stamps - t0) * 1e-9, ee_desired=des, ee_actual=act, ee_actual_odom=act_odom,
        effort_t=(np.array(et) - t0) * 1e-9,
        efforts=np.array([data.efforts[s] for s in et]) if et else np.zeros((0, 0)),
        effort_names=data.effort_names, error_t=(np.array(tt) - t0) * 1e-9,
        joint_errors=np.array([data.tracking_error[s] for s in tt]) if tt else np.zeros((0, 0)))


def metrics(series: Series, settle_time: float = 5.0,
            joint_names: Optional[Sequence[str]] = None,
            path_start: Optional[Sequence[float]] = None) -> Dict[str, object]:
    """
    Return the tracking metrics of a run (errors in m and rad, efforts in N m).

    ``path_start``: the first waypoint of the planned path [m]; ``ee_start_offset_m`` is then the
    distance of the actual tool point from it at the first step (the scenario's initial offset,
    which the planner and the controller's blend take up without a step: ``ee_initial_error_m``
    is the tracking error at that step).
    """
    err = np.linalg.norm(series.ee_actual - series.ee_desired, axis=1)
    late = series.t >= settle_time
    if not np.any(late):
        late = np.ones_like(series.t, dtype=bool)
    axis_err = series.ee_actual - series.ee_desired
    out: Dict[str, object] = {
        'ee_rms_error_m': float(np.sqrt(np.mean(err[late] ** 2))),
        'ee_max_error_m': float(np.max(err[late])),
        'ee_final_error_m': float(err[-1]),
        'ee_initial_error_m': float(err[0]),
        'ee_max_error_whole_run_m': float(np.max(err)),
        'ee_rms_error_xyz_m': [float(v) for v in np.sqrt(np.mean(axis_err[late] ** 2, axis=0))],
        'settle_time_s': settle_time,
        'samples': int(len(series.t)),
        'duration_s': float(series.t[-1]),
    }
    if path_start is not None:
        out['ee_start_offset_m'] = float(np.linalg.norm(series.ee_actual[0]
                                                        - np.asarray(path_start, dtype=float)))
    odom_err = np.linalg.norm(series.ee_actual_odom - series.ee_desired, axis=1)
    if np.any(np.isfinite(odom_err[late])):
        out['ee_rms_error_odom_m'] = float(np.sqrt(np.nanmean(odom_err[late] ** 2)))
    names = list(joint_names or series.effort_names)
    if series.joint_errors.size:
        jl = series.error_t >= settle_time
        jrms = np.sqrt(np.mean(series.joint_errors[jl] ** 2, axis=0))
        out['joint_rms_error_rad'] = dict(zip(names, (float(v) for v in jrms)))
    if series.efforts.size:
        out['effort_peak_nm'] = dict(zip(series.effort_names,
                                         (float(v) for v in np.max(np.abs(series.efforts),
                                                                   axis=0))))
    return out


def odometry_drift(data: RunData, window: Optional[float] = None) -> Optional[float]:
    """
    Return the platform's final odometry error [m]: |p_odom - p_truth| at the last /odom stamp.

    The last stamp in the evaluated window (see :func:`align`), so that the figure does not
    depend on how many messages a recorder caught after the run. The ground truth (stamped at
    the publish instants) is interpolated linearly to the odometry stamp (the wheel sample
    instant). Both start at the initial base pose. None without data.
    """
    if not data.odom or len(data.ground_truth) < 2:
        return None
    truth_t = np.array(sorted(data.ground_truth))
    last = truth_t[-1]
    if data.ee_desired:
        last = min(last, _window(data, window)[1])
    stamps = [t for t in data.odom if truth_t[0] <= t <= last]
    if not stamps:
        return None
    stamp = max(stamps)
    truth_p = np.array([data.ground_truth[t] for t in truth_t])
    p = np.array([np.interp(stamp, truth_t, truth_p[:, k]) for k in range(2)])
    return float(np.linalg.norm(data.odom[stamp][:2] - p))
