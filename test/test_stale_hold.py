"""
Stale arm states in closed loop on the simulator: the arm is held where it was, not dropped.

Real pybullet with the package's robot and actuator models (the MX-64's armature and friction,
stiction solved as a constraint) and its loop timing, lockstep; the controller's loop
(``control/loop.py``) with the package's parameters. The arm moves along a trajectory, then its
states stop coming for a second: the loop stops (zero wheel effort, the arm at its static
torque of the pose it had, no feedback). The same run with zero effort during that second (what
the loop did before) shows what is avoided: the arm falls.
"""

import numpy as np
import pytest

from vdc_mm_control.control.factory import build_loop
from vdc_mm_control.control.loop import Mode
from vdc_mm_control.params.resolver import resolve
from vdc_mm_control.sim.factory import build_robot

START = [0.0, 0.0, -0.2450, 0.4074, 1.7356]     # the seed's start posture (arm bent)
RATE = np.array([0.0, 0.0, 0.15, 0.25, -0.3])    # [rad/s] the arm moving when the states stop


def run(zero_while_stale: bool):
    """Return (true arm positions while stale, the loop's modes while stale)."""
    sim_v = resolve('pybullet_sim')
    sim_v.update(initial_joint_positions=START)
    robot = build_robot(sim_v)
    try:
        loop = build_loop(resolve('vdc_controller')).loop
        state = robot.state()
        times = np.linspace(0.0, 4.0, 41)
        knots = np.asarray(START)[None, :] + times[:, None] * RATE[None, :]
        loop.set_trajectory(robot.names, times, knots, np.tile(RATE, (41, 1)),
                            np.zeros_like(knots), stamp=0.0)
        fed_until = state.time + 1.5
        arm, modes = [], []
        while state.time < fed_until + 1.0:
            t = state.time
            if t <= fed_until:
                loop.set_joint_state(robot.names, state.position, state.velocity, state.effort,
                                     t, t)
            res = loop.step(t, t)
            efforts = res.efforts
            if t > fed_until:
                modes.append(res.mode)
                if res.mode == Mode.STALE:
                    arm.append(np.array(state.true_position[2:]))
                    if zero_while_stale:
                        efforts = np.zeros_like(efforts)
            state = robot.step(efforts)
        return np.array(arm), modes
    finally:
        robot.close()


@pytest.fixture(scope='module')
def held():
    return run(zero_while_stale=False)


def test_stale_arm_states_hold_the_arm_where_it_was(held):
    arm, modes = held
    assert Mode.TRACKING in modes[:3] and modes[-1] == Mode.STALE     # stale after 0.1 s
    assert len(arm) > 50
    moved = np.abs(arm - arm[0]).max(axis=0)
    # when the stop comes the arm moves faster than the plan's 0.3 rad/s: for input_timeout the
    # loop tracked states that no longer changed (measured 0.5-0.7 rad/s, by the wheel observer's
    # bandwidth). It coasts to rest on its friction, v^2 / 2a at ~4 rad/s^2: 0.03-0.07 rad,
    # a fraction of the drop without the hold (> 0.3 rad, below); then it stays there
    assert np.all(moved < 0.1), moved
    rest = arm[len(arm) // 2:]
    assert np.all(np.ptp(rest, axis=0) < 1e-3), np.ptp(rest, axis=0)


def test_zero_effort_while_stale_drops_the_arm():
    """What the hold avoids (and that the check above can fail): with zero effort it falls."""
    arm, _ = run(zero_while_stale=True)
    moved = np.abs(arm - arm[0]).max(axis=0)
    assert np.max(moved) > 0.3, moved
