"""
The controller on emulated hardware: both drivers against their pty emulators, over DDS.

``vdc_controller`` (timer mode, as on the robot), ``dynamixel_arm_driver`` and
``wheel_base_driver`` run as processes with the shipped configuration files; the MX-64 bus and
the base MCU are the project's emulators on pseudo-terminals. The servos are frozen at a posture,
so with a trajectory that holds that posture the controller must command exactly the gravity
torque (Pinocchio, reduced through the wheel kinematics) and the servos' Goal Current registers
must hold that torque converted with the datasheet units. This is the sim <-> hardware
interchangeability check: the controller runs unchanged against the drivers. All three run in
real time: where SCHED_FIFO is permitted, every thread of theirs has ``thread_priority`` 50.
"""

import math
import os
import pathlib

from builtin_interfaces.msg import Duration
from node_process import can_use_fifo, NodeProcess, policies
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vdc_mm_control.core.baselines import reduced_dynamics
from vdc_mm_control.core.model import RobotModel
from vdc_mm_control.dynamixel.emulator import MX64Emulator
from vdc_mm_control.resources import default_urdf
from vdc_mm_control.ros_common import qos
from vdc_mm_control.wheel_base.emulator import WheelBaseEmulator
from vdc_mm_control.wheel_base.protocol import Mode

CONFIG = pathlib.Path(__file__).resolve().parent.parent / 'config'
NAMES = ['wheel_right_joint', 'wheel_left_joint', 'arm_joint_1', 'arm_joint_2', 'arm_joint_3']
POSTURE = {1: -0.245, 2: 0.407, 3: 1.736}     # servo angles = joint angles (offsets 0, dir +1)
KT = 1.463                                     # config/dynamixel_arm_driver.yaml
AMPS_PER_UNIT = 3.36e-3                        # MX-64(2.0) Goal Current unit (e-Manual)


pytestmark = pytest.mark.usefixtures('short_gil_slices')


def hold(q):
    msg = JointTrajectory()
    msg.joint_names = list(NAMES)
    for t in (0, 30):
        pt = JointTrajectoryPoint(positions=[float(v) for v in q], velocities=[0.0] * 5,
                                  accelerations=[0.0] * 5)
        pt.time_from_start = Duration(sec=t)
        msg.points.append(pt)
    return msg


def test_controller_drives_emulated_hardware(tmp_path, ros_node):
    arm = MX64Emulator(2.0, [1, 2, 3], link=str(tmp_path / 'ttyDXL'), precise_timing=False,
                       initial_positions=POSTURE).start()
    base = WheelBaseEmulator(link=str(tmp_path / 'ttyBASE')).start()
    procs = []
    try:
        for i in POSTURE:
            arm.freeze(i)
        states = ros_node.subscribe(JointState, '/joint_states', qos.STATE_PUB)
        efforts = ros_node.subscribe(JointState, '/vdc_controller/commanded_efforts',
                                     qos.MONITOR)
        traj = ros_node.publisher(JointTrajectory, '/vdc_controller/joint_trajectory',
                                  qos.LATCHED)
        procs = [
            NodeProcess('dynamixel_arm_driver',
                        params_files=[str(CONFIG / 'dynamixel_arm_driver.yaml')],
                        params={'port': str(tmp_path / 'ttyDXL'), 'packet_timeout_margin': 20.0,
                                'watchdog': 0.5, 'command_timeout': 0.5}).start(),
            NodeProcess('wheel_base_driver',
                        params_files=[str(CONFIG / 'wheel_base_driver.yaml')],
                        params={'port': str(tmp_path / 'ttyBASE')}).start(),
            NodeProcess('vdc_controller', params_files=[str(CONFIG / 'vdc_controller.yaml')],
                        params={'control_mode': 'timer', 'control_rate': 50.0,
                                'input_timeout': 0.5}).start(),
        ]
        seen = {}

        def have_all():
            for m in states:
                seen.update(zip(m.name, m.position))
            return all(n in seen for n in NAMES)
        assert ros_node.spin_until(have_all, 30.0), '\n'.join(p.output for p in procs)
        q = np.array([seen[n] for n in NAMES])
        assert np.allclose(q[2:], [POSTURE[i] for i in (1, 2, 3)], atol=2 * math.pi / 4096)
        traj.publish(hold(q))

        # The oracle: gravity torque at the measured posture, saturated at the URDF limits.
        model = RobotModel.from_urdf(default_urdf(), base='differential_drive',
                                     wheel_joints=NAMES[:2], arm_joints=NAMES[2:])
        _, g = reduced_dynamics(model, model.pin_model.createData(), q, np.zeros(5))
        g = np.clip(g, -model.effort_limits, model.effort_limits)
        assert ros_node.spin_until(lambda: len(efforts) > 20, 20.0), \
            '\n'.join(p.output for p in procs)
        tau = np.array(efforts[-1].effort)
        assert np.allclose(tau[2:], g[2:], atol=2e-3), (tau, g)
        assert np.all(np.abs(tau[:2]) < 2e-3), tau  # wheels at rest on flat ground

        expected = [round(g[2 + k] / KT / AMPS_PER_UNIT) for k in range(3)]
        goals = [arm.read_item(i, 'goal_current') for i in (1, 2, 3)]
        goals = [v - 65536 if v >= 32768 else v for v in goals]
        assert np.allclose(goals, expected, atol=2), (goals, expected)
        assert all(arm.read_item(i, 'torque_enable') == 1 for i in (1, 2, 3))
        # Driven in current mode. A single snapshot can fall into a moment the MCU spends
        # DISABLED (a watchdog trip on a loaded machine, re-enabled within MODE_RETRY), so wait.
        assert ros_node.spin_until(lambda: base.snapshot()['mode'] == Mode.CURRENT, 10.0), \
            (base.snapshot(), '\n'.join(p.output for p in procs))
        assert base.snapshot()['accepted'] > 0
        if can_use_fifo():
            for p in procs:
                rows = policies(p.proc.pid)
                assert all(r == (os.SCHED_FIFO, 50) for r in rows), (p.args[:4], rows)

        codes = [p.stop() for p in reversed(procs)]
        assert codes == [0, 0, 0], '\n'.join(p.output for p in procs)
        assert all(arm.read_item(i, 'torque_enable') == 0 for i in (1, 2, 3))
        assert base.snapshot()['mode'] == Mode.DISABLED      # motors disabled on shutdown
    finally:
        for p in procs:
            if p.running():
                p.stop()
        arm.stop()
        base.stop()
