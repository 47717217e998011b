"""
Actuator models of every joint: parameters, the YAML loader, and the per-joint runtime model.

One home for the actuators (docs/actuators.md): the simulator (``sim/actuation.py``), the
Pinocchio test plant (``core/plant.py``), the controller's nominal model (``RobotModel``), the
wheel-base emulator (``wheel_base/plant.py``) and the docs read the same parameters, normally
from ``<urdf stem>.actuators.yaml`` next to the URDF. SI units, all values on the OUTPUT side of
the gearbox (joint side). No ROS, no pybullet.

Model of one joint, with the commanded effort tau_c [N m] (what the driver receives):

* Command (the driver's conversion): goal current i_c = clamp(tau_c / k_c, +-I_max), rounded to
  the servo's current unit if ``current_resolution`` > 0. k_c = ``command_torque_constant``.
* ``servo`` (Dynamixel in current mode): the servo's own current loop is taken as ideal within
  the voltage envelope, i = clamp(i_c, (-V - k_t qd) / R, (V - k_t qd) / R), and the delivered
  motor torque is tau_m = k_t i (k_t = true ``torque_constant``, k_t qd = back-EMF).
* ``dc_motor`` (the base MCU's current loop): every MCU tick (``mcu_period``) the firmware's
  integer PI (:class:`vdc_mm_control.wheel_base.firmware` ``_Pi``, the one implementation)
  turns the setpoint i_c [mA] minus the measured current into a duty d in permille, saturated
  at +-1000 (PWM at the supply voltage). The measurement (:func:`current_reading_ma`) is the
  mean of ``current_samples`` ADC conversions (steps of ``current_sense_resolution``) spread
  evenly over one PWM period, each of the armature current with its PWM ripple at that phase
  (``pwm_frequency``; peak-to-peak V |d| (1 - |d|) / (L f_pwm), sign-magnitude PWM with
  low-side recirculation): the ripple dithers the conversions, so the mean resolves the
  current below one ADC step (docs/actuators.md, "The current measurement"). The armature
  circuit L di/dt = d V / 1000 - R i - k_t qd is integrated exactly for a constant voltage
  over each interval (:func:`rl_current_step`) and tau_m = k_t * (mean current over the
  step).
* Friction, opposing the motion: viscous f_v qd plus a Coulomb-type torque of capacity

      C(qd, tau_m) = f_c + mu |tau_m| + (f_s + mu_s |tau_m|) exp(-(|qd| / v_s)^alpha)

  (Coulomb f_c, Stribeck peak f_s at rest decaying with the Stribeck velocity v_s, load-dependent
  gearbox friction mu |tau_m| as in BAM, arXiv 2410.08650). When the joint slides the friction
  torque is -C sign(qd); at rest it is whatever holds the joint still, up to C (a constraint in
  pybullet, a box-constrained impulse in the Pinocchio plant).
* The rotor: armature A = N^2 J_rotor [kg m^2], added to the joint's diagonal of the mass matrix
  (Pinocchio's ``model.armature``).

The controller's nominal VDC actuator parameters [J_m, f_v, f_c, f_0] are (A, f_v, f_c + f_s, 0)
(:meth:`ActuatorParams.nominal_vdc_parameters`): the VDC actuator model has neither the Stribeck
shape nor the load-dependent term.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import math
import os
from typing import Dict, Iterable, List, Optional, Sequence, Tuple, Union

from vdc_mm_control.errors import ModelError, yaml_error_text

KINDS = ('servo', 'dc_motor')

#: The node/keyword parameter every actuator-file error names.
PARAM = 'actuator_file'

#: File name suffix of the actuator file next to a URDF: ``<stem>.actuators.yaml``.
SUFFIX = '.actuators.yaml'


@dataclass(frozen=True)
class ActuatorParams:
    """
    One actuator type (or one joint's actuator, after its overrides), SI, output side.

    name: the type name in the file. kind: 'servo' or 'dc_motor'.
    gear_ratio N [-] (informational: every value below is already at the output).
    torque_constant k_t [N m/A]: true output torque per motor current (= N x motor Kt; for a DC
    motor also the back-EMF constant at the output [V s/rad]).
    command_torque_constant k_c [N m/A]: what the driver divides the effort by to get a current.
    resistance R [ohm] (winding plus bridge), supply_voltage V [V], current_limit I_max [A].
    current_resolution [A]: the servo's goal-current unit (0: continuous).
    armature A [kg m^2]: reflected rotor inertia N^2 J_rotor.
    coulomb f_c [N m], stribeck f_s [N m], stribeck_velocity v_s [rad/s], stribeck_exponent
    alpha [-], viscous f_v [N m s/rad], load_friction mu [-], load_friction_stribeck mu_s [-].
    dc_motor only: inductance L [H], current_gains (kp [permille/mA], ki [permille/(mA tick)])
    of the MCU's current PI, mcu_period [s] (the PI tick), current_sense_resolution [A] (ADC
    step, 0: exact), pwm_frequency [Hz] (0: the ADC sees the mean current, no ripple),
    current_samples [-] (ADC conversions averaged per tick, an integer >= 1).
    """

    name: str
    kind: str
    torque_constant: float
    command_torque_constant: float
    resistance: float
    supply_voltage: float
    current_limit: float
    gear_ratio: float = 1.0
    current_resolution: float = 0.0
    armature: float = 0.0
    coulomb: float = 0.0
    stribeck: float = 0.0
    stribeck_velocity: float = 0.1
    stribeck_exponent: float = 2.0
    viscous: float = 0.0
    load_friction: float = 0.0
    load_friction_stribeck: float = 0.0
    inductance: float = 0.0
    current_gains: Tuple[float, float] = (0.0, 0.0)
    mcu_period: float = 0.001
    current_sense_resolution: float = 0.0
    pwm_frequency: float = 0.0
    current_samples: float = 1.0
    description: str = ''

    # ------------------------------------------------------------------ derived quantities
    @property
    def stall_torque(self) -> float:
        """Return the delivered torque at zero speed, k_t min(I_max, V / R) [N m]."""
        return self.torque_constant * min(self.current_limit,
                                          self.supply_voltage / self.resistance)

    @property
    def no_load_speed(self) -> float:
        """Return the speed where the supply voltage equals the back-EMF, V / k_t [rad/s]."""
        return self.supply_voltage / self.torque_constant

    def nominal_vdc_parameters(self) -> Tuple[float, float, float, float]:
        """Return the VDC actuator's nominal [J_m, f_v, f_c, f_0] = (A, f_v, f_c + f_s, 0)."""
        return (self.armature, self.viscous, self.coulomb + self.stribeck, 0.0)

    def scaled(self, armature: float = 1.0, viscous: float = 1.0,
               friction: float = 1.0) -> 'ActuatorParams':
        """Return a copy with armature, viscous and Coulomb-type terms multiplied by factors."""
        return replace(self, armature=self.armature * armature, viscous=self.viscous * viscous,
                       coulomb=self.coulomb * friction, stribeck=self.stribeck * friction,
                       load_friction=self.load_friction * friction,
                       load_friction_stribeck=self.load_friction_stribeck * friction)


_FLOAT_FIELDS = tuple(f.name for f in fields(ActuatorParams)
                      if f.name not in ('name', 'kind', 'current_gains', 'description'))
_REQUIRED = ('kind', 'torque_constant', 'command_torque_constant', 'resistance',
             'supply_voltage', 'current_limit')
_REQUIRED_DC = ('inductance', 'current_gains')
_POSITIVE = ('torque_constant', 'command_torque_constant', 'resistance', 'supply_voltage',
             'current_limit', 'gear_ratio', 'stribeck_velocity', 'stribeck_exponent',
             'mcu_period')
_OVERRIDABLE = tuple(f.name for f in fields(ActuatorParams) if f.name not in ('name', 'kind'))


def _error(where: str, msg: str, path: str = '') -> ModelError:
    src = f'actuator file {path!r}: ' if path else 'actuator parameters: '
    return ModelError(f'{src}{where}: {msg}', param=PARAM)


def _number(value, where: str, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _error(where, f'must be a number, got {value!r}', path)
    out = float(value)
    if not math.isfinite(out):
        raise _error(where, f'must be finite, got {value!r}', path)
    return out


def _build(name: str, values: dict, where: str, path: str) -> ActuatorParams:
    """Check one type's (or joint's) values and return the params; errors name the key."""
    kw: Dict[str, object] = {'name': name}
    for key, value in values.items():
        w = f'{where}.{key}'
        if key == 'kind':
            if value not in KINDS:
                raise _error(w, f'must be one of {KINDS}, got {value!r}', path)
            kw[key] = value
        elif key == 'description':
            kw[key] = str(value)
        elif key == 'current_gains':
            if not isinstance(value, (list, tuple)) or len(value) != 2:
                raise _error(w, f'must be [kp, ki], got {value!r}', path)
            gains = tuple(_number(v, w, path) for v in value)
            if min(gains) < 0.0:
                raise _error(w, f'must be >= 0, got {list(gains)}', path)
            kw[key] = gains
        elif key in _FLOAT_FIELDS:
            kw[key] = _number(value, w, path)
        else:
            raise _error(w, 'unknown key (valid: kind, ' + ', '.join(_OVERRIDABLE) + ')', path)
    for key in _REQUIRED + (_REQUIRED_DC if kw.get('kind') == 'dc_motor' else ()):
        if key not in kw:
            raise _error(f'{where}.{key}', 'missing (required)', path)
    for key in _FLOAT_FIELDS:
        if key in kw:
            v = kw[key]
            if key in _POSITIVE and not v > 0.0:
                raise _error(f'{where}.{key}', f'must be > 0, got {v}', path)
            if v < 0.0:
                raise _error(f'{where}.{key}', f'must be >= 0, got {v}', path)
    n = kw.get('current_samples', 1.0)
    if n < 1.0 or n != int(n):
        raise _error(f'{where}.current_samples', f'must be an integer >= 1, got {n}', path)
    if kw['kind'] == 'dc_motor' and not kw['inductance'] > 0.0:
        raise _error(f'{where}.inductance', f"must be > 0, got {kw['inductance']}", path)
    return ActuatorParams(**kw)


@dataclass
class ActuatorSet:
    """
    A loaded actuator file: the types and the joint map (overrides applied).

    path: the file ('' when built in code). types: type name -> params. joints: joint name ->
    that joint's params (name = the type's name).
    """

    path: str = ''
    types: Dict[str, ActuatorParams] = field(default_factory=dict)
    joints: Dict[str, ActuatorParams] = field(default_factory=dict)

    def for_joints(self, names: Iterable[str]) -> List[ActuatorParams]:
        """Return the params of the named joints in order; ModelError names a missing one."""
        out = []
        for n in names:
            if n not in self.joints:
                raise _error(f'joints.{n}', 'no actuator for this joint (add it to the joint '
                             'map, or run with ideal actuators)', self.path)
            out.append(self.joints[n])
        return out


def parse_actuators(data: object, path: str = '') -> ActuatorSet:
    """
    Build an :class:`ActuatorSet` from the parsed YAML of an actuator file.

    Layout: ``actuator_types: {name: {kind: ..., <field>: value}}`` and ``joints: {joint:
    type_name}`` or ``joints: {joint: {type: type_name, <field>: override}}``. Raises ModelError
    (param 'actuator_file') naming the key at fault.
    """
    if not isinstance(data, dict):
        raise _error('top level', 'must be a mapping with actuator_types and joints', path)
    for key in data:
        if key not in ('actuator_types', 'joints'):
            raise _error(str(key), 'unknown key (valid: actuator_types, joints)', path)
    raw_types = data.get('actuator_types')
    raw_joints = data.get('joints')
    if not isinstance(raw_types, dict) or not raw_types:
        raise _error('actuator_types', 'missing or not a non-empty mapping', path)
    if not isinstance(raw_joints, dict) or not raw_joints:
        raise _error('joints', 'missing or not a non-empty mapping', path)
    types = {}
    for name, values in raw_types.items():
        where = f'actuator_types.{name}'
        if not isinstance(values, dict):
            raise _error(where, 'must be a mapping of parameters', path)
        types[str(name)] = _build(str(name), values, where, path)
    joints = {}
    for joint, spec in raw_joints.items():
        where = f'joints.{joint}'
        overrides: dict = {}
        if isinstance(spec, str):
            tname = spec
        elif isinstance(spec, dict):
            if 'type' not in spec:
                raise _error(f'{where}.type', 'missing (the actuator type of this joint)', path)
            tname = spec['type']
            overrides = {k: v for k, v in spec.items() if k != 'type'}
        else:
            raise _error(where, f'must be a type name or a mapping, got {spec!r}', path)
        if tname not in types:
            raise _error(f'{where}.type', f'unknown actuator type {tname!r} (defined: '
                         f'{", ".join(types)})', path)
        if 'kind' in overrides:
            raise _error(f'{where}.kind', 'cannot be overridden per joint', path)
        base = types[tname]
        merged = {f.name: getattr(base, f.name) for f in fields(ActuatorParams)
                  if f.name != 'name'}
        merged['current_gains'] = list(base.current_gains)
        merged.update(overrides)
        joints[str(joint)] = _build(tname, merged, where, path)
    return ActuatorSet(path=path, types=types, joints=joints)


def load_actuator_file(path: str) -> ActuatorSet:
    """Read and check an actuator YAML file; ModelError (param 'actuator_file') says why not."""
    import yaml
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise ModelError(f'cannot read actuator file {path!r}: {exc}', param=PARAM) from exc
    except yaml.YAMLError as exc:
        raise ModelError(f'actuator file {path!r} is not valid YAML: {yaml_error_text(exc)}',
                         param=PARAM) from exc
    return parse_actuators(data, path)


def default_actuator_file(urdf_path: str) -> str:
    """Return ``<urdf stem>.actuators.yaml`` next to the URDF (whether or not it exists)."""
    return os.path.splitext(urdf_path)[0] + SUFFIX


ActuatorSpec = Union[None, str, ActuatorSet]


def resolve_actuators(urdf_path: str, spec: ActuatorSpec = 'auto') -> Optional[ActuatorSet]:
    """
    Return the actuator set a URDF runs with.

    spec: 'auto' (or '') loads ``<urdf stem>.actuators.yaml`` if it exists (else None; always
    None for a URDF given as text, ``urdf_path`` ''); a path
    loads that file (it must exist); an :class:`ActuatorSet` is used as is; None gives None.
    """
    if spec is None or isinstance(spec, ActuatorSet):
        return spec
    if not isinstance(spec, str):
        raise ModelError(f"actuators must be 'auto', a path, an ActuatorSet or None, got "
                         f'{spec!r}', param=PARAM)
    if spec in ('auto', ''):
        if not urdf_path:
            return None                 # URDF text: no file next to it
        candidate = default_actuator_file(urdf_path)
        return load_actuator_file(candidate) if os.path.isfile(candidate) else None
    return load_actuator_file(spec)


# ---------------------------------------------------------------------- runtime models
def rl_current_step(i0: float, voltage: float, back_emf: float, resistance: float,
                    inductance: float, dt: float, decay: Optional[float] = None
                    ) -> Tuple[float, float]:
    """
    Integrate L di/dt = V - R i - e exactly over dt (V, e constant); return (i(dt), mean i).

    i(t) = i_inf + (i0 - i_inf) exp(-t R / L), i_inf = (V - e) / R; the mean over [0, dt] is
    i_inf + (i0 - i_inf) (1 - a) L / (R dt), a = exp(-dt R / L) (pass ``decay`` = a to skip the
    exp).
    """
    a = math.exp(-dt * resistance / inductance) if decay is None else decay
    i_inf = (voltage - back_emf) / resistance
    d = i0 - i_inf
    return i_inf + d * a, i_inf + d * (1.0 - a) * inductance / (resistance * dt)


def pwm_ripple(duty: float, phase: float, supply_voltage: float, inductance: float,
               pwm_frequency: float) -> float:
    """
    Return the armature current's PWM ripple at a phase of the PWM period [A] (mean 0).

    Sign-magnitude PWM at duty |d| (d in [-1, 1]) with low-side recirculation: the ripple rises
    linearly from -dI/2 to dI/2 during the on-time (phase < |d|) and falls back during the
    off-time, dI = V |d| (1 - |d|) / (L f_pwm), with the sign of d. This is the linear-ramp limit
    of the RL exponentials for L / R >> 1 / f_pwm (within 3 % of dI at L / R = 5.9 / f_pwm,
    test_actuators). ``pwm_frequency`` 0: no ripple.
    """
    a = duty if duty >= 0.0 else -duty
    if not (pwm_frequency > 0.0 and 0.0 < a < 1.0):
        return 0.0
    pp = supply_voltage * a * (1.0 - a) / (inductance * pwm_frequency)
    r = pp * (phase / a - 0.5) if phase < a else pp * (0.5 - (phase - a) / (1.0 - a))
    return r if duty > 0.0 else -r


def current_reading_ma(current: float, duty: float, supply_voltage: float, inductance: float,
                       lsb_ma: float, pwm_frequency: float, samples: int) -> int:
    """
    Return the MCU's current reading [mA]: the mean of ``samples`` ADC conversions.

    The conversions are triggered by the PWM timer, one per PWM period at the phases
    (k + 1/2) / samples (k = 0 .. samples - 1), so together they sample one period evenly; each
    reads current + :func:`pwm_ripple` [A] at its phase, rounded to the ADC step ``lsb_ma``
    (0: exact); the mean is rounded to 1 mA (the firmware's integer). Where the ripple spans an
    ADC step the conversions fall on different codes and the mean resolves the current to
    ~lsb / samples; no ripple (``pwm_frequency`` 0) or one sample: the plain quantiser.
    """
    total = 0.0
    for k in range(samples):
        x = (current + pwm_ripple(duty, (k + 0.5) / samples, supply_voltage, inductance,
                                  pwm_frequency)) * 1000.0
        total += round(x / lsb_ma) * lsb_ma if lsb_ma > 0.0 else x
    return int(round(total / samples))


class JointActuator:
    """
    Runtime model of one joint's actuator (base of :class:`ServoDrive`, :class:`DcMotorDrive`).

    ``torque(effort, velocity, dt)`` returns the delivered motor torque tau_m [N m] (mean over
    dt) for the commanded effort [N m] at joint rate ``velocity`` [rad/s];
    ``friction_capacity(velocity, tau_m)`` the Coulomb-type capacity C [N m] (module docstring);
    ``viscous`` and ``armature`` are the linear terms. Plain floats: this runs every physics step.
    """

    def __init__(self, params: ActuatorParams) -> None:
        """Cache the parameters as floats."""
        p = params
        self.params = p
        self.kt = p.torque_constant
        self.kc = p.command_torque_constant
        self.r = p.resistance
        self.v_supply = p.supply_voltage
        self.i_max = p.current_limit
        self.armature = p.armature
        self.viscous = p.viscous
        self._fc = p.coulomb
        self._mu = p.load_friction
        self._fs = p.stribeck
        self._mus = p.load_friction_stribeck
        self._vs = p.stribeck_velocity
        self._alpha = p.stribeck_exponent
        self._stribeck = p.stribeck > 0.0 or p.load_friction_stribeck > 0.0
        self.current = 0.0

    def reset(self) -> None:
        """Forget the electrical state (currents, integrators)."""
        self.current = 0.0

    def command_current(self, effort: float) -> float:
        """Return the goal current i_c = clamp(effort / k_c, +-I_max) [A] (driver conversion)."""
        i = effort / self.kc
        lim = self.i_max
        return lim if i > lim else -lim if i < -lim else i

    def friction_capacity(self, velocity: float, motor_torque: float) -> float:
        """Return C = f_c + mu |tau_m| + (f_s + mu_s |tau_m|) exp(-(|qd|/v_s)^alpha) [N m]."""
        a = motor_torque if motor_torque >= 0.0 else -motor_torque
        c = self._fc + self._mu * a
        if self._stribeck:
            x = (velocity if velocity >= 0.0 else -velocity) / self._vs
            c += (self._fs + self._mus * a) * math.exp(-(x ** self._alpha))
        return c

    def torque(self, effort: float, velocity: float, dt: float) -> float:  # pragma: no cover
        """Return the delivered motor torque [N m] (overridden)."""
        raise NotImplementedError


class ServoDrive(JointActuator):
    """A servo in current mode: ideal current loop inside the voltage envelope (module doc)."""

    def __init__(self, params: ActuatorParams) -> None:
        """Cache the goal-current unit as well."""
        super().__init__(params)
        self._res = params.current_resolution

    def torque(self, effort: float, velocity: float, dt: float = 0.0) -> float:
        """Return tau_m = k_t clamp(i_c, (-V - k_t qd)/R, (V - k_t qd)/R) [N m]."""
        i = self.command_current(effort)
        if self._res > 0.0:
            i = round(i / self._res) * self._res
        emf = self.kt * velocity
        hi = (self.v_supply - emf) / self.r
        lo = (-self.v_supply - emf) / self.r
        i = hi if i > hi else lo if i < lo else i
        self.current = i
        return self.kt * i


class DcMotorDrive(JointActuator):
    """
    A DC gear motor behind the base MCU's PI current loop with PWM at the supply voltage.

    The PI is the firmware's (integer Q16.16 arithmetic, conditional-integration anti-windup);
    it runs every ``mcu_period`` on its own clock, so any physics step works (1 ms = one tick).
    ``duty`` [permille] and ``current`` [A] are the latest values.
    """

    def __init__(self, params: ActuatorParams) -> None:
        """Set up the PI (firmware gains) and the electrical state."""
        from vdc_mm_control.wheel_base.firmware import _Pi  # the MCU's one PI implementation
        super().__init__(params)
        self._pi = _Pi(*params.current_gains)
        self.l_h = params.inductance
        self.tick = params.mcu_period
        self._adc_ma = params.current_sense_resolution * 1000.0
        self._pwm_hz = params.pwm_frequency
        self._samples = int(params.current_samples)
        self._lim_ma = int(params.current_limit * 1000.0)
        self._decay_tick = math.exp(-self.tick * self.r / self.l_h)
        self.duty = 0
        self._to_tick = 0.0

    def reset(self) -> None:
        """Zero the current, the duty and the PI integrator; the next call starts with a tick."""
        self.current = 0.0
        self.duty = 0
        self._to_tick = 0.0
        self._pi.reset()

    def setpoint_ma(self, effort: float) -> int:
        """Return the MCU setpoint [mA]: the driver's round(effort / k_c), clamped to the limit."""
        ma = int(round(effort / self.kc * 1000.0))
        lim = self._lim_ma
        return lim if ma > lim else -lim if ma < -lim else ma

    def measured_ma(self) -> int:
        """Return the MCU's reading of the present current [mA] (:func:`current_reading_ma`)."""
        return current_reading_ma(self.current, self.duty * 1e-3, self.v_supply, self.l_h,
                                  self._adc_ma, self._pwm_hz, self._samples)

    def torque(self, effort: float, velocity: float, dt: float) -> float:
        """Advance the MCU and the armature by dt at joint rate qd; return k_t * mean current."""
        sp = self.setpoint_ma(effort)
        emf = self.kt * velocity
        remaining = dt
        charge = 0.0
        while remaining > 1e-12:
            if self._to_tick <= 1e-12:
                self.duty, _ = self._pi.run(sp - self.measured_ma())
                self._to_tick = self.tick
            seg = remaining if remaining < self._to_tick else self._to_tick
            decay = self._decay_tick if seg == self.tick else None
            self.current, mean = rl_current_step(self.current, self.duty * 1e-3 * self.v_supply,
                                                 emf, self.r, self.l_h, seg, decay)
            charge += mean * seg
            remaining -= seg
            self._to_tick -= seg
        return self.kt * charge / dt


def make_drive(params: ActuatorParams) -> JointActuator:
    """Return the runtime model for one joint's params."""
    return DcMotorDrive(params) if params.kind == 'dc_motor' else ServoDrive(params)


def make_drives(params: Sequence[ActuatorParams]) -> List[JointActuator]:
    """Return one runtime model per joint."""
    return [make_drive(p) for p in params]
