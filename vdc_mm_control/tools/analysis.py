"""
Read a run's bag back and compute its tracking metrics (what ``metrics.json`` reports).

The actual end effector is evaluated from the simulator's ground truth (``/ground_truth/odom``,
full 3-D pose) and the measured arm angles (``/joint_states``) with the URDF's forward kinematics;
the desired one is the controller's ``/vdc_controller/end_effector/desired``, which is the forward
kinematics of the desired joint trajectory. Samples are joined on equal header stamps.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores


_TOPICS = ('/joint_states', '/ground_truth/odom', '/odom', '/vdc_controller/end_effector/desired',
           '/vdc_controller/end_effector/actual', '/vdc_controller/commanded_efforts',
           '/vdc_controller/tracking_error', '/vdc_controller/parameter_estimates')


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _quat_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@dataclass
class RunData:
    """Time series of one run, keyed by header stamp [ns]."""

    joint_names: List[str] = field(default_factory=list)
    joints: Dict[int, np.ndarray] = field(default_factory=dict)
    ground_truth: Dict[int, tuple] = field(default_factory=dict)
    odom: Dict[int, tuple] = field(default_factory=dict)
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
                if not data.joint_names:
                    data.joint_names = list(msg.name)
                if list(msg.name) == data.joint_names:
                    data.joints[_stamp_ns(msg.header)] = np.array(msg.position)
            elif topic in ('/ground_truth/odom', '/odom'):
                p, o = msg.pose.pose.position, msg.pose.pose.orientation
                target = data.ground_truth if topic == '/ground_truth/odom' else data.odom
                target[_stamp_ns(msg.header)] = (np.array([p.x, p.y, p.z]),
                                                 _quat_to_matrix(o.x, o.y, o.z, o.w))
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


def align(data: RunData, arm_fk, n_wheels: int, window: Optional[float] = None) -> Series:
    """
    Join desired and actual end effector on stamps; ``arm_fk(q_arm)`` is in base_link.

    Time 0 is the first control step; with ``window`` [s] only samples up to that time are kept
    (a run is evaluated over its trajectory plus a fixed settling time, however long it ran).
    """
    stamps = sorted(s for s in data.ee_desired if s in data.ground_truth and s in data.joints)
    if not stamps:
        raise ValueError('no common stamps between the desired end effector, the ground truth '
                         'and the joint states: did the controller run?')
    t0 = stamps[0]
    t_end = t0 + int(round(window * 1e9)) if window is not None else max(stamps)
    stamps = [s for s in stamps if s <= t_end]
    des, act, act_odom = [], [], []
    for s in stamps:
        pos, rot = data.ground_truth[s]
        q = data.joints[s]
        act.append(pos + rot @ arm_fk(q[n_wheels:]))
        des.append(data.ee_desired[s])
        act_odom.append(data.ee_actual_odom.get(s, np.full(3, np.nan)))
    et = sorted(s for s in data.efforts if t0 <= s <= t_end)
    tt = sorted(s for s in data.tracking_error if t0 <= s <= t_end)
    return Series(
        t=(np.array(stamps) - t0) * 1e-9, ee_desired=np.array(des), ee_actual=np.array(act),
        ee_actual_odom=np.array(act_odom),
        effort_t=(np.array(et) - t0) * 1e-9,
        efforts=np.array([data.efforts[s] for s in et]) if et else np.zeros((0, 0)),
        effort_names=data.effort_names, error_t=(np.array(tt) - t0) * 1e-9,
        joint_errors=np.array([data.tracking_error[s] for s in tt]) if tt else np.zeros((0, 0)))


def metrics(series: Series, settle_time: float = 5.0,
            joint_names: Optional[Sequence[str]] = None) -> Dict[str, object]:
    """Return the tracking metrics of a run (errors in m and rad, efforts in N m)."""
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
