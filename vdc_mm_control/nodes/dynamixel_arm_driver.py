"""
The ``dynamixel_arm_driver`` node: Dynamixel servos in current (P2) / torque (P1) mode.

Servo models per joint (``models``): MX-64 (Protocol 2.0 MX-64(2.0) or Protocol 1.0), XM430-W350
and XM540-W270 (Protocol 2.0). Inputs: ``/arm_controller/commands`` (std_msgs/Float64MultiArray,
joint torques [N m] in the order of ``joints``), ``/emergency_stop`` (std_msgs/Bool, latched:
true = torque off until released). Outputs: ``/joint_states`` (position [rad], velocity
[rad/s], effort [N m] from the measured current, stamped right after the read),
``/diagnostics``. Services: ``~/reboot`` (std_srvs/Trigger: the documented hardware-error
recovery) and ``~/set_torque`` (std_srvs/SetBool).

This file only wires parameters, topics, services and diagnostics to the ROS-free
:class:`~vdc_mm_control.dynamixel.bus_loop.BusLoop`, which owns the bus in its own thread (one
read plus one write per cycle at ``rate``; no valid command for ``command_timeout`` -> the servos
hold their present position, or zero current; adapter lost -> retry every
``reconnect_period``). Signals are handled by ``run_node`` (ros_common/node_main.py).
"""

from __future__ import annotations

import threading
from typing import Callable, List, Optional, Tuple

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from vdc_mm_control.dynamixel import bus_loop as bl, control_table as ct
from vdc_mm_control.dynamixel.bus import BusConfig, DynamixelBus
from vdc_mm_control.errors import MessageError
from vdc_mm_control.params import specs
from vdc_mm_control.ros_common import diagnostics as diag, qos
from vdc_mm_control.ros_common.log import node_logger
from vdc_mm_control.ros_common.messages import make_joint_state, parse_command
from vdc_mm_control.ros_common.node_main import main_for
from vdc_mm_control.ros_common.params import ParameterSet

_LEVELS = {bl.OK: diag.OK, bl.WARN: diag.WARN, bl.ERROR: diag.ERROR, bl.STALE: diag.STALE}


SPECS = specs('dynamixel_arm_driver')

#: Parameters the bus loop reads at run time (the others are read once at start-up).
_LIVE = ('torque_constants', 'zero_offsets', 'directions', 'effort_limits', 'current_limit',
         'command_timeout', 'on_command_timeout', 'on_shutdown', 'rate', 'reconnect_period',
         'error_budget')


def _cross_check(v: dict) -> Optional[Tuple[str, str]]:
    """Per-joint lists that may be empty, and the models a protocol can take."""
    n = len(v['joints'])
    for name in ('models', 'torque_constants'):
        if v[name] and len(v[name]) != n:
            return name, (f"must be [] or have one element per entry of 'joints' ({n}), got "
                          f'{len(v[name])}')
    for k, name in enumerate(v['models']):
        try:
            ct.model(name, v['protocol_version'])
        except ValueError as exc:
            return 'models', f'entry {k} ({v["joints"][k]}): {exc}'
    return None


def loop_settings(p) -> bl.LoopSettings:
    """Return the bus loop's settings built from the node's parameter values."""
    return bl.LoopSettings(joints=list(p['joints']),
                           **{name: p[name] for name in _LIVE})


class DynamixelArmDriver(Node):
    """rclpy node for a chain of Dynamixel servos (see module docstring)."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, connect to the servos (safe sequence) and start the bus thread."""
        super().__init__('dynamixel_arm_driver', **kwargs)
        self.real_time = True                # thread_priority applies (ros_common/node_main.py)
        self._log = node_logger(self)
        self.params = ParameterSet(self, SPECS, cross_check=_cross_check,
                                   on_change=self._on_params)
        p = self.params
        self.joints: List[str] = list(p['joints'])
        self.ids: List[int] = list(p['ids'])
        self._latest: Optional[Tuple[object, List[float], List[float], List[float]]] = None
        self._latest_lock = threading.Lock()
        self.published = 0
        cfg = BusConfig(port=p['port'], baudrate=p['baudrate'], protocol=p['protocol_version'],
                        ids=self.ids, return_delay_time=p['return_delay_time'],
                        watchdog=p['watchdog'] if p['protocol_version'] >= 2.0 else 0.0,
                        latency_ms=p['latency_timer'],
                        timeout_margin_ms=p['packet_timeout_margin'],
                        fast_sync_read=p['fast_sync_read'], models=list(p['models']),
                        joints=self.joints)
        self.bus = DynamixelBus(cfg)
        self.loop = bl.BusLoop(self.bus, loop_settings(p), on_sample=self._on_sample,
                               clock=lambda: self.get_clock().now(), log=self._log)
        self.loop.connect(p['connect_timeout'])       # StartupError -> exit code 2
        try:
            self._setup_ros(cfg)
        except Exception:
            try:
                self.bus.set_torque(False)
            finally:
                self.bus.close()
            raise

    def _setup_ros(self, cfg: BusConfig) -> None:
        self.pub_js = self.create_publisher(JointState, '/joint_states', qos.STATE_PUB)
        self.rejects = diag.RejectLog(self, '/arm_controller/commands')
        self.create_subscription(Float64MultiArray, '/arm_controller/commands', self._on_command,
                                 qos.COMMAND)
        self.create_subscription(Bool, '/emergency_stop', self._on_estop, qos.LATCHED)
        self.create_service(Trigger, '~/reboot', self._on_reboot)
        self.create_service(SetBool, '~/set_torque', self._on_set_torque)
        self._gc = self.create_guard_condition(self._publish_latest)

        self.diagnostics = diag.Diagnostics(self, f'dynamixel:{cfg.port}')
        self.diagnostics.add_task('bus', self._diag_bus)
        self.diagnostics.add_task('command', self._diag_command)
        for j, i in zip(self.joints, self.ids):
            self.diagnostics.add_task(f'servo {j} (ID {i})', self._diag_servo_fn(i))
        self.loop.start()
        models = ', '.join(f'{i}: {m.name}' for i, m in self.bus.models.items())
        self.get_logger().info(
            f'{len(self.ids)} servos (protocol {cfg.protocol}; {models}) on {cfg.port} at '
            f'{cfg.baudrate} bps -> {self.joints}; bus loop {self.params["rate"]} Hz; no '
            f'command for {self.params["command_timeout"]} s -> '
            f'{self.params["on_command_timeout"]}')

    def _on_params(self, names: List[str]) -> None:
        changed = [n for n in names if n in _LIVE]
        if changed:
            self.loop.configure(**{n: self.params[n] for n in changed})

    # --- executor side: inputs ----------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            efforts = parse_command(msg, len(self.joints))
        except MessageError as exc:
            self.rejects.reject(str(exc))
            return
        self.loop.set_command(efforts)

    def _on_estop(self, msg: Bool) -> None:
        self.loop.set_estop(bool(msg.data))

    def _on_reboot(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = self.loop.request_reboot(timeout=10.0)
        return response

    def _on_set_torque(self, request: SetBool.Request, response: SetBool.Response):
        response.success, response.message = self.loop.request_torque(bool(request.data))
        return response

    # --- outputs ------------------------------------------------------------------------------
    def _on_sample(self, stamp, pos: List[float], vel: List[float], eff: List[float]) -> None:
        """Bus thread: keep the cycle's joint values and wake the executor."""
        with self._latest_lock:
            self._latest = (stamp, pos, vel, eff)
        self._gc.trigger()

    def _publish_latest(self) -> None:
        with self._latest_lock:
            latest, self._latest = self._latest, None
        if latest is None:
            return
        stamp, pos, vel, eff = latest
        self.pub_js.publish(make_joint_state(self.joints, pos, vel, eff, stamp.to_msg()))
        self.published += 1

    # --- diagnostics --------------------------------------------------------------------------
    def _diag_bus(self):
        level, message, values = self.loop.bus_report()
        values['joint_states published'] = self.published
        return _LEVELS[level], message, values

    def _diag_command(self):
        level, message, values = self.loop.command_report()
        values = {**self.rejects.values(), **values}
        if not self.loop.estop and self.rejects.count:
            return self.rejects.level(), f'{self.rejects.count} commands rejected', values
        return _LEVELS[level], message, values

    def _diag_servo_fn(self, dxl_id: int) -> Callable:
        def task():
            level, message, values = self.loop.servo_report(dxl_id)
            return _LEVELS[level], message, values
        return task

    # --- shutdown -----------------------------------------------------------------------------
    def shutdown_safely(self) -> None:
        """Stop the bus thread; it applies ``on_shutdown`` (torque off or hold) on its way out."""
        loop = getattr(self, 'loop', None)
        if loop is None:
            self.bus.close()
            return
        if not loop.stop():
            self.get_logger().error('bus thread did not stop; torque state unknown')


main = main_for(DynamixelArmDriver)

if __name__ == '__main__':
    main()
