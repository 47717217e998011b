"""
Control tables and the servo model table (addresses, sizes, defaults, units, limits).

One home for every per-model fact the driver and the emulator use (:data:`MODELS`):

* MX-64 under Protocol 1.0 (model 310) and MX-64(2.0) under Protocol 2.0 (model 311): ROBOTIS
  e-Manual, as compiled in docs/hardware.md sections 1 and 2;
* XM430-W350 (model 1020) and XM540-W270 (model 1120), Protocol 2.0 only: e-Manual pages
  ``docs/en/dxl/x/xm430-w350.md`` and ``xm540-w270.md`` (control tables) and
  ``_data/dxl_x_info.yml`` (stall figures), quoted in docs/dynamixel_arm_driver.md
  "Servo models".

The X series' Protocol 2.0 control table has the MX(2.0) addresses for every item used here
(Operating Mode 11, Current Limit 38, Torque Enable 64, Bus Watchdog 98, Goal Current 102,
Goal Position 116, Present Current/Velocity/Position 126/128/132, Indirect Address 168...);
what differs is the defaults (model number, Current Limit, Velocity Limit, Position P Gain)
and the current unit (2.69 mA instead of 3.36 mA).
"""

from dataclasses import dataclass, replace
from typing import Dict, Optional, Tuple


@dataclass(frozen=True)
class Item:
    """
    One control-table item.

    Fields:
        name: e-Manual name (snake case).
        addr: start address.
        size: size in bytes (1, 2 or 4).
        access: 'R' or 'RW'.
        default: value after power-up / reboot (None: not modelled).
        signed: two's complement value.
        eeprom: in the EEPROM area (P2: write-locked while torque is on).
    """

    name: str
    addr: int
    size: int
    access: str = 'RW'
    default: Optional[int] = 0
    signed: bool = False
    eeprom: bool = False


# --- Protocol 2.0, MX-64(2.0), model number 311 -----------------------------------------------
P2_MODEL_NUMBER = 311
# Bus Watchdog needs firmware v38 or later (e-Manual control_table_buswatchdog.md).
P2_MIN_FIRMWARE_WATCHDOG = 38

P2_ITEMS: Tuple[Item, ...] = (
    Item('model_number', 0, 2, 'R', P2_MODEL_NUMBER, eeprom=True),
    Item('model_information', 2, 4, 'R', 0, eeprom=True),
    Item('firmware_version', 6, 1, 'R', 41, eeprom=True),
    Item('id', 7, 1, 'RW', 1, eeprom=True),
    Item('baud_rate', 8, 1, 'RW', 1, eeprom=True),
    Item('return_delay_time', 9, 1, 'RW', 250, eeprom=True),
    Item('drive_mode', 10, 1, 'RW', 0, eeprom=True),
    Item('operating_mode', 11, 1, 'RW', 3, eeprom=True),
    Item('secondary_id', 12, 1, 'RW', 255, eeprom=True),
    Item('protocol_version', 13, 1, 'RW', 2, eeprom=True),
    Item('homing_offset', 20, 4, 'RW', 0, signed=True, eeprom=True),
    Item('moving_threshold', 24, 4, 'RW', 10, eeprom=True),
    Item('temperature_limit', 31, 1, 'RW', 80, eeprom=True),
    Item('max_voltage_limit', 32, 2, 'RW', 160, eeprom=True),
    Item('min_voltage_limit', 34, 2, 'RW', 95, eeprom=True),
    Item('pwm_limit', 36, 2, 'RW', 885, eeprom=True),
    Item('current_limit', 38, 2, 'RW', 1941, eeprom=True),
    Item('acceleration_limit', 40, 4, 'RW', 32767, eeprom=True),
    Item('velocity_limit', 44, 4, 'RW', 435, eeprom=True),
    Item('max_position_limit', 48, 4, 'RW', 4095, eeprom=True),
    Item('min_position_limit', 52, 4, 'RW', 0, eeprom=True),
    Item('shutdown', 63, 1, 'RW', 0x34, eeprom=True),
    Item('torque_enable', 64, 1, 'RW', 0),
    Item('led', 65, 1, 'RW', 0),
    Item('status_return_level', 68, 1, 'RW', 2),
    Item('registered_instruction', 69, 1, 'R', 0),
    Item('hardware_error_status', 70, 1, 'R', 0),
    Item('velocity_i_gain', 76, 2, 'RW', 1920),
    Item('velocity_p_gain', 78, 2, 'RW', 100),
    Item('position_d_gain', 80, 2, 'RW', 0),
    Item('position_i_gain', 82, 2, 'RW', 0),
    Item('position_p_gain', 84, 2, 'RW', 850),
    Item('feedforward_2nd_gain', 88, 2, 'RW', 0),
    Item('feedforward_1st_gain', 90, 2, 'RW', 0),
    Item('bus_watchdog', 98, 1, 'RW', 0, signed=True),
    Item('goal_pwm', 100, 2, 'RW', 0, signed=True),
    Item('goal_current', 102, 2, 'RW', 0, signed=True),
    Item('goal_velocity', 104, 4, 'RW', 0, signed=True),
    Item('profile_acceleration', 108, 4, 'RW', 0),
    Item('profile_velocity', 112, 4, 'RW', 0),
    Item('goal_position', 116, 4, 'RW', 0, signed=True),
    Item('realtime_tick', 120, 2, 'R', 0),
    Item('moving', 122, 1, 'R', 0),
    Item('moving_status', 123, 1, 'R', 0),
    Item('present_pwm', 124, 2, 'R', 0, signed=True),
    Item('present_current', 126, 2, 'R', 0, signed=True),
    Item('present_velocity', 128, 4, 'R', 0, signed=True),
    Item('present_position', 132, 4, 'R', 0, signed=True),
    Item('velocity_trajectory', 136, 4, 'R', 0, signed=True),
    Item('position_trajectory', 140, 4, 'R', 0, signed=True),
    Item('present_input_voltage', 144, 2, 'R', 120),
    Item('present_temperature', 146, 1, 'R', 35),
)

P2_OPERATING_MODE_CURRENT = 0
P2_OPERATING_MODE_POSITION = 3
P2_OPERATING_MODE_EXTENDED_POSITION = 4
P2_OPERATING_MODE_CURRENT_BASED_POSITION = 5
P2_INDIRECT_ADDRESS_1 = 168      # Indirect Address 1..28: 168, 170, ..., 222
P2_INDIRECT_DATA_1 = 224         # Indirect Data 1..28: 224..251
P2_INDIRECT_COUNT = 28
P2_INDIRECT_ADDRESS_29 = 578     # Indirect Address 29..56: 578..632
P2_INDIRECT_DATA_29 = 634        # Indirect Data 29..56: 634..661
P2_TABLE_SIZE = 662

# Status packet ERR byte (P2): bit 7 = Alert, bits 0..6 = error number.
P2_ERR_ALERT = 0x80
P2_ERR_RESULT_FAIL = 0x01
P2_ERR_INSTRUCTION = 0x02
P2_ERR_CRC = 0x03
P2_ERR_DATA_RANGE = 0x04
P2_ERR_DATA_LENGTH = 0x05
P2_ERR_DATA_LIMIT = 0x06
P2_ERR_ACCESS = 0x07

# Hardware Error Status / Shutdown bits (P2).
P2_HW_ERROR_BITS: Dict[int, str] = {
    0x01: 'input voltage',
    0x04: 'overheating',
    0x08: 'motor encoder',
    0x10: 'electrical shock',
    0x20: 'overload',
}

# --- Protocol 1.0, MX-64T/AT/R/AR, model number 310 -------------------------------------------
P1_MODEL_NUMBER = 310

P1_ITEMS: Tuple[Item, ...] = (
    Item('model_number', 0, 2, 'R', P1_MODEL_NUMBER, eeprom=True),
    Item('firmware_version', 2, 1, 'R', 41, eeprom=True),
    Item('id', 3, 1, 'RW', 1, eeprom=True),
    Item('baud_rate', 4, 1, 'RW', 34, eeprom=True),
    Item('return_delay_time', 5, 1, 'RW', 250, eeprom=True),
    Item('cw_angle_limit', 6, 2, 'RW', 0, eeprom=True),
    Item('ccw_angle_limit', 8, 2, 'RW', 4095, eeprom=True),
    Item('temperature_limit', 11, 1, 'RW', 80, eeprom=True),
    Item('min_voltage_limit', 12, 1, 'RW', 60, eeprom=True),
    Item('max_voltage_limit', 13, 1, 'RW', 240, eeprom=True),
    Item('max_torque', 14, 2, 'RW', 1023, eeprom=True),
    Item('status_return_level', 16, 1, 'RW', 2, eeprom=True),
    Item('alarm_led', 17, 1, 'RW', 36, eeprom=True),
    Item('shutdown', 18, 1, 'RW', 36, eeprom=True),
    Item('multi_turn_offset', 20, 2, 'RW', 0, eeprom=True),
    Item('resolution_divider', 22, 1, 'RW', 1, eeprom=True),
    Item('torque_enable', 24, 1, 'RW', 0),
    Item('led', 25, 1, 'RW', 0),
    Item('d_gain', 26, 1, 'RW', 0),
    Item('i_gain', 27, 1, 'RW', 0),
    Item('p_gain', 28, 1, 'RW', 32),
    Item('goal_position', 30, 2, 'RW', 0),
    Item('moving_speed', 32, 2, 'RW', 0),
    Item('torque_limit', 34, 2, 'RW', 1023),
    Item('present_position', 36, 2, 'R', 0),
    Item('present_speed', 38, 2, 'R', 0),
    Item('present_load', 40, 2, 'R', 0),
    Item('present_voltage', 42, 1, 'R', 120),
    Item('present_temperature', 43, 1, 'R', 35),
    Item('registered', 44, 1, 'R', 0),
    Item('moving', 46, 1, 'R', 0),
    Item('lock', 47, 1, 'RW', 0),
    Item('punch', 48, 2, 'RW', 0),
    Item('realtime_tick', 50, 2, 'R', 0),
    Item('current', 68, 2, 'RW', 2048),
    Item('torque_ctrl_mode_enable', 70, 1, 'RW', 0),
    Item('goal_torque', 71, 2, 'RW', 0),
    Item('goal_acceleration', 73, 1, 'RW', 0),
)
P1_TABLE_SIZE = 74

# Status packet ERR bits (P1).
P1_ERR_BITS: Dict[int, str] = {
    0x01: 'input voltage',
    0x02: 'angle limit',
    0x04: 'overheating',
    0x08: 'range',
    0x10: 'checksum',
    0x20: 'overload',
    0x40: 'instruction',
}
P1_ERR_INPUT_VOLTAGE = 0x01
P1_ERR_RANGE = 0x08
P1_ERR_CHECKSUM = 0x10
P1_ERR_OVERLOAD = 0x20
P1_ERR_INSTRUCTION = 0x40

# --- Per-cycle read blocks -----------------------------------------------------------------
# P2: one SYNC READ of the Indirect Data block; byte k of the block mirrors the address below.
P2_READ_MAP: Tuple[Tuple[str, int, int], ...] = (
    # (name, source address, size)
    ('present_current', 126, 2),
    ('present_velocity', 128, 4),
    ('present_position', 132, 4),
    ('hardware_error_status', 70, 1),
    ('bus_watchdog', 98, 1),
    ('present_input_voltage', 144, 2),
    ('present_temperature', 146, 1),
    ('torque_enable', 64, 1),
)
# P1: one BULK READ of a contiguous range per servo (each ID listed once): 36..70 covers
# Present Position/Speed/Load/Voltage/Temperature, Current(68) and Torque Ctrl Mode Enable(70).
P1_READ_START = 36
P1_READ_LENGTH = 35


def p2_read_layout() -> Tuple[Dict[str, Tuple[int, int]], int]:
    """Offsets of the P2 indirect read block: ({name: (offset, size)}, total length)."""
    layout: Dict[str, Tuple[int, int]] = {}
    off = 0
    for name, _addr, size in P2_READ_MAP:
        layout[name] = (off, size)
        off += size
    return layout, off


def p2_indirect_sources() -> Tuple[int, ...]:
    """Source address of each Indirect Address slot 1..n for the P2 read block."""
    out = []
    for _name, addr, size in P2_READ_MAP:
        out.extend(addr + k for k in range(size))
    return tuple(out)


def items_by_name(protocol: float) -> Dict[str, Item]:
    """Items of one protocol's control table keyed by name (the MX-64's; addresses only)."""
    items = P2_ITEMS if protocol >= 2.0 else P1_ITEMS
    return {it.name: it for it in items}


def item(protocol: float, name: str) -> Item:
    """Look up one item's address and size by name (KeyError names the item)."""
    table = items_by_name(protocol)
    if name not in table:
        raise KeyError(f'no item {name!r} in the protocol {protocol} control table')
    return table[name]


def decode_bits(value: int, bits: Dict[int, str]) -> str:
    """Human-readable list of set bits, e.g. 'overload, overheating' ('' for none)."""
    return ', '.join(name for bit, name in sorted(bits.items()) if value & bit)


# --- Servo models ----------------------------------------------------------------------------
def _with_defaults(items: Tuple[Item, ...], **defaults: int) -> Tuple[Item, ...]:
    """Copy of ``items`` with the power-up defaults of the named items replaced."""
    unknown = set(defaults) - {it.name for it in items}
    if unknown:
        raise KeyError(f'no items {sorted(unknown)} to override')
    return tuple(replace(it, default=defaults[it.name]) if it.name in defaults else it
                 for it in items)


#: The servo's own position loop while it holds (Current-based Position mode, or P1 position
#: control), as the emulator and the simulator model it: I = clamp(HOLD_KP (q_goal - q) -
#: HOLD_KD qd, +-I_max) [A]. ESTIMATE: ROBOTIS does not publish the loop in SI units; these give
#: a holding stiffness of ~29 N m/rad on an MX-64 (docs/dynamixel_arm_driver.md).
HOLD_KP = 20.0     # [A/rad]
HOLD_KD = 0.5      # [A s/rad]


def hold_current(goal: float, q: float, qd: float, bound: float, kp: float = HOLD_KP,
                 kd: float = HOLD_KD) -> float:
    """Return the hold loop's current I = clamp(kp (goal - q) - kd qd, +-bound) [A]."""
    amps = kp * (goal - q) - kd * qd
    return max(-bound, min(bound, amps))


@dataclass(frozen=True)
class ServoModel:
    """
    One servo model under one protocol: identity, units, limits and datasheet figures.

    Fields:
        name: the name used in the ``models`` parameter ('MX-64', 'XM430-W350', ...).
        protocol: 1.0 or 2.0 (the MX-64 has one entry per firmware).
        model_number: Model Number(0), what PING returns.
        firmware_name: how ROBOTIS names this firmware / variant (for messages).
        current_unit_a: A per unit of Goal/Present Current (P2) or Goal Torque (P1).
        current_limit_raw: power-up Current Limit(38) (P2); P1: the 10-bit Goal Torque maximum.
        velocity_unit_rpm: rev/min per unit of Present Velocity (P2) / Present Speed (P1).
        stall_torque: N m at 12 V (datasheet, "peak stall torque read from transient state").
        stall_current: A at 12 V (datasheet).
        torque_constant: N m/A at 12 V as the e-Manual quotes it (stall torque / stall
            current, rounded): the starting value of ``torque_constants``; calibrate.
        items: the control table with this model's power-up defaults.
    """

    name: str
    protocol: float
    model_number: int
    firmware_name: str
    current_unit_a: float
    current_limit_raw: int
    velocity_unit_rpm: float
    stall_torque: float
    stall_current: float
    torque_constant: float
    items: Tuple[Item, ...]

    @property
    def max_current(self) -> float:
        """Power-up current limit [A]: Current Limit(38) x unit (P1: 1023 x 4.5 mA)."""
        return self.current_limit_raw * self.current_unit_a

    @property
    def label(self) -> str:
        """E.g. 'XM430-W350 (model number 1020, Protocol 2.0)'."""
        return (f'{self.firmware_name} (model number {self.model_number}, '
                f'Protocol {self.protocol:.1f})')


#: Every supported model, keyed by (name, protocol). Sources in the module docstring.
MODELS: Dict[Tuple[str, float], ServoModel] = {
    ('MX-64', 2.0): ServoModel(
        'MX-64', 2.0, P2_MODEL_NUMBER, 'MX-64(2.0)', current_unit_a=0.00336,
        current_limit_raw=1941, velocity_unit_rpm=0.229, stall_torque=6.0, stall_current=4.1,
        torque_constant=1.463, items=P2_ITEMS),
    ('MX-64', 1.0): ServoModel(
        'MX-64', 1.0, P1_MODEL_NUMBER, 'MX-64T/AT (Protocol 1.0 firmware)', current_unit_a=0.0045,
        current_limit_raw=1023, velocity_unit_rpm=0.114, stall_torque=6.0, stall_current=4.1,
        torque_constant=1.463, items=P1_ITEMS),
    ('XM430-W350', 2.0): ServoModel(
        'XM430-W350', 2.0, 1020, 'XM430-W350', current_unit_a=0.00269, current_limit_raw=1193,
        velocity_unit_rpm=0.229, stall_torque=4.1, stall_current=2.3, torque_constant=1.783,
        items=_with_defaults(P2_ITEMS, model_number=1020, current_limit=1193,
                             velocity_limit=200, position_p_gain=800)),
    ('XM540-W270', 2.0): ServoModel(
        'XM540-W270', 2.0, 1120, 'XM540-W270', current_unit_a=0.00269, current_limit_raw=2047,
        velocity_unit_rpm=0.229, stall_torque=10.6, stall_current=4.4, torque_constant=2.409,
        items=_with_defaults(P2_ITEMS, model_number=1120, current_limit=2047,
                             velocity_limit=128, position_p_gain=800)),
}

#: Names accepted by the ``models`` parameter.
MODEL_NAMES: Tuple[str, ...] = tuple(dict.fromkeys(name for name, _p in MODELS))
DEFAULT_MODEL = 'MX-64'


def model(name: str, protocol: float) -> ServoModel:
    """Return the model ``name`` under ``protocol`` (ValueError says what exists)."""
    key = (name, 2.0 if protocol >= 2.0 else 1.0)
    if key in MODELS:
        return MODELS[key]
    if name not in MODEL_NAMES:
        raise ValueError(f'unknown servo model {name!r}; supported: {", ".join(MODEL_NAMES)}')
    protocols = sorted(p for n, p in MODELS if n == name)
    raise ValueError(f'{name} has no Protocol {key[1]:.1f} firmware here (Protocol '
                     f'{", ".join(f"{p:.1f}" for p in protocols)} only); a Protocol 1.0 bus '
                     f'takes only {", ".join(n for n, p in MODELS if p == 1.0)}')


def model_by_number(model_number: int) -> Optional[ServoModel]:
    """Return the supported model whose Model Number is ``model_number``, or None."""
    for m in MODELS.values():
        if m.model_number == model_number:
            return m
    return None
