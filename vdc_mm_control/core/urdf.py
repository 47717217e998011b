"""
The one URDF loader of the model, the planner and the simulator: vendor files as shipped (no ROS).

:func:`load_description` reads a robot description (a file path, ``package://`` or ``file://``
URI, or the URDF text itself, as a Jazzy stack publishes it on ``robot_description``) and
returns a :class:`RobotDescription`: the URDF text prepared so that Pinocchio and pybullet read
the same robot, the differential-drive geometry, and the notices of what was changed
(docs/robot_model.md "Vendor URDFs"):

* **Joints that are not listed** (``wheel_joints``/``arm_joints``): every movable joint that is
  not listed (gripper fingers, mimic joints, sensor mounts, a locked wheel of a fixed-base study)
  becomes a fixed joint at its ``locked_joints`` position (default 0, or the nearest limit when 0
  is outside the limits; a mimic joint at ``multiplier * q_master + offset``). Branches hanging
  from fixed joints (fingers, cameras) are then lumped into their parent body by Pinocchio, and
  pybullet holds them exactly (a fixed joint has no degree of freedom).
* **Wheel axes from rounded rpy** (``rpy="-1.57 0 0"``): a wheel axis within ``AXIS_TOLERANCE``
  (2 mrad) of the axle (the line joining the wheel centres) is squared up by turning the joint's
  origin by the smallest rotation that aligns it (a wheel frame's -1.57 becomes -pi/2); beyond
  that the description is refused. Arm axes are left as written (nothing expects a direction
  there; TF from robot_state_publisher shows the same rounded frames).
* **Tool frame**: ``ee_frame`` defaults to ``ee_link``; when the file has no such frame the child
  link of the last arm joint is used.
* **Meshes**: ``package://pkg/...`` resolves through the ament index (``ament_index_python``),
  else through a folder named ``pkg`` at or above the URDF's folder (a source checkout);
  relative names resolve against the URDF's folder; every reference is made absolute.
  ``check_meshes=True`` (the simulator) requires every mesh file to exist: a missing one is an
  error naming the file and the link, or with ``missing_meshes='primitive'`` a visual is dropped
  and a collision mesh becomes the box with the link's mass and principal moments of inertia
  (dropped for a massless link).

Every notice is returned (``RobotDescription.notices``, for the nodes' loggers) and logged once
per process on the ``vdc_mm_control.core.urdf`` logger. Errors are :class:`ModelError` naming the
parameter at fault (``robot_description_file``, ``wheel_joints``, ``arm_joints``, ``ee_frame``,
``locked_joints``, ``wheel_radius``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
import logging
import math
import os
from typing import Dict, List, Mapping, Optional, Sequence, Set, Tuple
import xml.etree.ElementTree as ET

import numpy as np

from vdc_mm_control.core.diff_drive import DiffDrive
from vdc_mm_control.core.spatial import axis_angle
from vdc_mm_control.errors import ModelError

LOG = logging.getLogger(__name__)

#: Largest wheel-axis tilt from the axle that is squared up [rad] (rounded rpy: 1.57 is 0.8 mrad
#: short of pi/2).
AXIS_TOLERANCE = 2e-3
#: The default tool frame name; when absent the tool frame is the last arm link.
DEFAULT_EE_FRAME = 'ee_link'
MOVABLE = ('revolute', 'continuous', 'prismatic')
MISSING_MESHES = ('error', 'primitive')
#: Smallest edge of a primitive collision box [m].
MIN_BOX_EDGE = 1e-3

_reported: Set[str] = set()


# ---------------------------------------------------------------------- small geometry
def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """Return R = Rz(yaw) Ry(pitch) Rx(roll), the URDF convention for ``rpy``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def matrix_rpy(rot: np.ndarray) -> Tuple[float, float, float]:
    """Return (roll, pitch, yaw) of a rotation matrix (inverse of :func:`rpy_matrix`)."""
    sp = -float(rot[2, 0])
    if abs(sp) < 1.0 - 1e-12:
        return (math.atan2(rot[2, 1], rot[2, 2]), math.asin(sp), math.atan2(rot[1, 0], rot[0, 0]))
    pitch = math.copysign(0.5 * math.pi, sp)     # gimbal lock: put the whole turn in roll
    return (math.atan2(math.copysign(1.0, sp) * rot[0, 1], rot[1, 1]), pitch, 0.0)


def _vec(text: Optional[str], default: Sequence[float]) -> np.ndarray:
    if text is None or not text.split():
        return np.array(default, dtype=float)
    vals = [float(v) for v in text.split()]
    if len(vals) != 3:
        raise ValueError(f'expected 3 numbers, got {text!r}')
    return np.array(vals)


def _fmt(values: Sequence[float]) -> str:
    return ' '.join(repr(float(v)) for v in values)


def _origin(el: ET.Element) -> Tuple[np.ndarray, np.ndarray]:
    o = el.find('origin')
    if o is None:
        return np.eye(3), np.zeros(3)
    return rpy_matrix(_vec(o.get('rpy'), (0, 0, 0))), _vec(o.get('xyz'), (0, 0, 0))


def _set_origin(el: ET.Element, rot: np.ndarray, pos: np.ndarray) -> None:
    o = el.find('origin')
    if o is None:
        o = ET.SubElement(el, 'origin')
    o.set('xyz', _fmt(pos))
    o.set('rpy', _fmt(matrix_rpy(rot)))


# ---------------------------------------------------------------------- the description
@dataclass(frozen=True)
class JointData:
    """One URDF joint as written (before locking): SI units, origin in the parent link frame."""

    name: str
    type: str  # noqa: A003 - the URDF attribute's name
    parent: str
    child: str
    rotation: np.ndarray
    translation: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    effort: float
    velocity: float
    mimic: Optional[Tuple[str, float, float]]   # (master, multiplier, offset)

    @property
    def movable(self) -> bool:
        """Return whether the joint has a degree of freedom the loader knows (1-DOF)."""
        return self.type in MOVABLE


@dataclass
class RobotDescription:
    """
    A loaded robot description: what every consumer builds its robot from.

    text: the prepared URDF (locked joints fixed, wheel axes squared up, mesh paths absolute);
    path: the file it came from ('' for URDF text); base_dir: the folder relative names resolve
    against ('' if none); root_link; joints: every joint as written; links: every link name;
    locked: joint -> position the unlisted movable joints are held at [rad or m];
    ee_frame: the tool frame (None if none was asked for); drive: the differential drive (None
    without two wheel joints); notices: what was changed, one line each.
    """

    text: str
    path: str
    base_dir: str
    root_link: str
    joints: Dict[str, JointData]
    links: List[str]
    locked: Dict[str, float]
    ee_frame: Optional[str]
    drive: Optional[DiffDrive]
    notices: List[str] = field(default_factory=list)
    tree: Optional[ET.Element] = None

    @property
    def source(self) -> str:
        """Return the file path, or '<URDF text>' for a description given as text."""
        return self.path or '<URDF text>'

    def joint_limits(self) -> Dict[str, dict]:
        """Return per joint: type, parent/child link, effort/velocity/position limits."""
        return {n: {'type': j.type, 'child': j.child, 'parent': j.parent, 'effort': j.effort,
                    'velocity': j.velocity, 'lower': j.lower, 'upper': j.upper}
                for n, j in self.joints.items()}

    def element(self) -> ET.Element:
        """Return a copy of the prepared URDF tree (to edit further, e.g. for pybullet)."""
        return copy.deepcopy(self.tree)


def is_urdf_text(source: str) -> bool:
    """Return whether ``source`` is URDF text rather than a path (it starts with '<')."""
    return isinstance(source, str) and source.lstrip().startswith('<')


def _report(notices: List[str], message: str) -> None:
    notices.append(message)
    if message not in _reported:
        _reported.add(message)
        LOG.warning(message)


def _package_dir(package: str, base_dir: str) -> Optional[str]:
    """Return the share folder of ``package`` (ament index, then a folder at/above base_dir)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return get_package_share_directory(package)
    except Exception:  # noqa: B902 - not installed, not in the index, or no ament at all
        pass
    if package == 'vdc_mm_control':
        from vdc_mm_control.resources import share_dir
        return str(share_dir())
    d = os.path.abspath(base_dir) if base_dir else ''
    while d:
        if os.path.basename(d) == package:
            return d
        if os.path.isdir(os.path.join(d, package)):
            return os.path.join(d, package)
        parent = os.path.dirname(d)
        d = '' if parent == d else parent
    return None


def resolve_uri(uri: str, base_dir: str = '') -> Optional[str]:
    """
    Return the file path of a URDF file reference, or None if it cannot be resolved.

    ``package://pkg/rel`` -> <share of pkg>/rel (ament index, then a folder named pkg at or above
    ``base_dir``); ``file:///abs`` -> /abs; an absolute path as is; a relative path against
    ``base_dir``.
    """
    if uri.startswith('package://'):
        package, _, rel = uri[len('package://'):].partition('/')
        root = _package_dir(package, base_dir)
        return os.path.join(root, rel) if root else None
    if uri.startswith('file://'):
        return uri[len('file://'):]
    if '://' in uri:
        return None
    if os.path.isabs(uri):
        return uri
    return os.path.join(base_dir, uri) if base_dir else None


def _read(source: str, base_dir: Optional[str]) -> Tuple[ET.Element, str, str]:
    if not isinstance(source, str) or not source.strip():
        raise ModelError(f'no robot description given ({source!r})', 'robot_description_file')
    if is_urdf_text(source):
        text, path = source, ''
        folder = os.path.abspath(base_dir) if base_dir else ''
    else:
        path = resolve_uri(source, base_dir or os.getcwd()) or source
        if path.endswith('.xacro'):
            raise ModelError(f'{source!r} is a xacro file: run xacro on it first (or pass the '
                             'robot_description text)', 'robot_description_file')
        try:
            with open(path, encoding='utf-8') as fh:
                text = fh.read()
        except OSError as exc:
            raise ModelError(f'cannot read URDF {source!r}: {exc}',
                             'robot_description_file') from None
        folder = os.path.dirname(os.path.abspath(path))
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f'cannot read URDF {path or "text"!r}: not XML ({exc})',
                         'robot_description_file') from None
    if root.tag != 'robot':
        raise ModelError(f'cannot read URDF {path or "text"!r}: the root element is '
                         f'<{root.tag}>, not <robot>', 'robot_description_file')
    return root, path, folder


def _joint_data(el: ET.Element) -> JointData:
    name = el.get('name')
    jtype = el.get('type')
    parent, child = el.find('parent'), el.find('child')
    if not name or jtype is None or parent is None or child is None:
        raise ModelError(f'joint {name!r}: needs a name, a type, a parent and a child',
                         'robot_description_file')
    try:
        rot, pos = _origin(el)
        ax = el.find('axis')
        axis = _vec(None if ax is None else ax.get('xyz'), (1.0, 0.0, 0.0))
    except ValueError as exc:
        raise ModelError(f"joint '{name}': {exc}", 'robot_description_file') from None
    if jtype in MOVABLE:
        norm = float(np.linalg.norm(axis))
        if not norm > 0.0:
            raise ModelError(f"joint '{name}': zero axis", 'robot_description_file')
        axis = axis / norm
    lim = el.find('limit')

    def attr(key: str, default: float) -> float:
        if lim is None or lim.get(key) is None:
            return default
        return float(lim.get(key))
    effort, velocity = attr('effort', math.inf), attr('velocity', math.inf)
    lower, upper = attr('lower', -math.inf), attr('upper', math.inf)
    if jtype == 'continuous':
        lower, upper = -math.inf, math.inf
    mimic = None
    m = el.find('mimic')
    if m is not None and m.get('joint'):
        mimic = (m.get('joint'), float(m.get('multiplier', 1.0)), float(m.get('offset', 0.0)))
    return JointData(name, jtype, parent.get('link'), child.get('link'), rot, pos, axis,
                     lower, upper, effort if effort > 0 else math.inf,
                     velocity if velocity > 0 else math.inf, mimic)


def _lock_positions(joints: Dict[str, JointData], listed: Dict[str, str],
                    locked_joints: Mapping[str, float], notices: List[str]) -> Dict[str, float]:
    """Return the position of every unlisted movable joint; ModelError names the bad one."""
    for name, q in locked_joints.items():
        j = joints.get(name)
        if j is None:
            raise ModelError(f"locked_joints: '{name}' is not a joint of the URDF",
                             'locked_joints')
        if name in listed:
            raise ModelError(f"locked_joints: '{name}' is listed in {listed[name]}; a joint "
                             'is either driven or locked', 'locked_joints')
        if not j.movable:
            raise ModelError(f"locked_joints: '{name}' is a {j.type} joint, not a 1-DOF joint "
                             'that could be locked', 'locked_joints')
        if q is None:
            continue                    # listed without a position: the default below
        if not (isinstance(q, (int, float)) and math.isfinite(q)):
            raise ModelError(f"locked_joints: '{name}' = {q!r} is not a finite number",
                             'locked_joints')
        if not j.lower - 1e-9 <= q <= j.upper + 1e-9:
            raise ModelError(f"locked_joints: '{name}' = {q} is outside its limits "
                             f'[{j.lower}, {j.upper}]', 'locked_joints')
    todo = [n for n, j in joints.items() if n not in listed and j.type not in ('fixed',)]
    for name in todo:
        j = joints[name]
        if not j.movable:
            raise ModelError(f"joint '{name}' of type '{j.type}' is not listed and cannot be "
                             'locked (only revolute, continuous and prismatic joints can)',
                             'robot_description_file')
    pos: Dict[str, float] = {}
    how: Dict[str, str] = {}
    pending = list(todo)
    while pending:
        progress = False
        for name in list(pending):
            j = joints[name]
            if locked_joints.get(name) is not None:
                pos[name], how[name] = float(locked_joints[name]), 'given'
            elif j.mimic is not None and j.mimic[0] in joints and joints[j.mimic[0]].movable:
                master, mult, off = j.mimic
                if master in listed:
                    raise ModelError(
                        f"joint '{name}' mimics '{master}', which is in {listed[master]}: a "
                        'mimic joint can only follow a locked joint (list both, or neither)',
                        listed[master])
                if master not in pos:
                    continue
                pos[name], how[name] = mult * pos[master] + off, f'mimic of {master}'
            else:
                q = min(max(0.0, j.lower), j.upper)
                pos[name], how[name] = q, 'default' if q == 0.0 else 'nearest limit to 0'
            pending.remove(name)
            progress = True
        if not progress:
            raise ModelError(f'mimic joints follow each other in a loop: {pending}',
                             'robot_description_file')
    if pos:
        unit = {'prismatic': 'm'}
        items = ', '.join(f'{n} = {pos[n]:.6g} {unit.get(joints[n].type, "rad")} ({how[n]})'
                          for n in pos)
        _report(notices, f'locked {len(pos)} joint(s) not in wheel_joints/arm_joints: {items}; '
                         'set locked_joints to hold them elsewhere')
    return pos


def _lock(el: ET.Element, j: JointData, q: float) -> None:
    """Turn joint element ``el`` into a fixed joint at position q."""
    if j.type == 'prismatic':
        rot, pos = j.rotation, j.translation + j.rotation @ (j.axis * q)
    else:
        rot, pos = j.rotation @ axis_angle(j.axis, q), j.translation
    el.set('type', 'fixed')
    for tag in ('axis', 'limit', 'mimic', 'dynamics', 'safety_controller', 'calibration'):
        for sub in el.findall(tag):
            el.remove(sub)
    _set_origin(el, rot, pos)


def _root_body(root_link: str, joints_el: Dict[str, ET.Element]) -> Dict[str, Tuple]:
    """Return link -> (R, p) in the root frame for links fixed to the root (prepared tree)."""
    children: Dict[str, List[ET.Element]] = {}
    for el in joints_el.values():
        children.setdefault(el.find('parent').get('link'), []).append(el)
    out = {root_link: (np.eye(3), np.zeros(3))}
    stack = [root_link]
    while stack:
        link = stack.pop()
        r0, p0 = out[link]
        for el in children.get(link, []):
            if el.get('type') != 'fixed':
                continue
            rot, pos = _origin(el)
            child = el.find('child').get('link')
            out[child] = (r0 @ rot, p0 + r0 @ pos)
            stack.append(child)
    return out


def _collision_radius(link: Optional[ET.Element]) -> Optional[float]:
    if link is None:
        return None
    for col in link.findall('collision'):
        for tag in ('cylinder', 'sphere'):
            g = col.find(f'geometry/{tag}')
            if g is not None and g.get('radius') is not None:
                return float(g.get('radius'))
    return None


def _wheels(root_link: str, joints: Dict[str, JointData], joints_el: Dict[str, ET.Element],
            links_el: Dict[str, ET.Element], wheel_joints: Sequence[str],
            wheel_radius: Optional[float], notices: List[str]) -> DiffDrive:
    """Square up the wheel axes in the prepared tree; return the drive."""
    body = _root_body(root_link, joints_el)
    centres, axes, radii = [], [], []
    for name in wheel_joints:
        j = joints[name]
        if j.type not in ('revolute', 'continuous'):
            raise ModelError(f"wheel joint '{name}' must be revolute/continuous, not {j.type}",
                             'wheel_joints')
        if j.parent not in body:
            raise ModelError(f"wheel joint '{name}' must be attached to the root link "
                             f"'{root_link}' (through fixed joints only), not to '{j.parent}'",
                             'wheel_joints')
        r0, p0 = body[j.parent]
        centres.append(p0 + r0 @ j.translation)
        axes.append(r0 @ j.rotation @ j.axis)
        if wheel_radius is not None:
            r = float(wheel_radius)
        else:
            r = _collision_radius(links_el.get(j.child))
            if r is None:
                raise ModelError(f"wheel link '{j.child}' of joint '{name}' has no collision "
                                 'cylinder (or sphere); give the wheel radius', 'wheel_radius')
        if not (r > 0.0 and math.isfinite(r)):
            raise ModelError(f"wheel radius of '{name}' must be > 0, got {r}", 'wheel_radius')
        radii.append(r)
    ez = np.array([0.0, 0.0, 1.0])
    d = centres[1] - centres[0]
    dh = d - (d @ ez) * ez
    if np.linalg.norm(dh) > 1e-6:
        ya = dh / np.linalg.norm(dh)
        for k, name in enumerate(wheel_joints):
            a = axes[k]
            target = ya if a @ ya > 0.0 else -ya
            tilt = math.acos(min(1.0, abs(float(a @ ya))))
            if tilt <= 1e-12:
                continue
            if tilt > AXIS_TOLERANCE:
                raise ModelError(
                    f"wheel joint '{name}': axis {np.round(a, 6).tolist()} (root frame) is not "
                    f'parallel to the axle {np.round(ya, 6).tolist()} (the line joining the wheel '
                    f'centres): {tilt * 1e3:.2f} mrad off, more than the '
                    f'{AXIS_TOLERANCE * 1e3:g} mrad of rounded rpy', 'wheel_joints')
            k_axis = np.cross(a, target)
            fix = axis_angle(k_axis / np.linalg.norm(k_axis), tilt)
            j = joints[name]
            r0, _ = body[j.parent]
            _set_origin(joints_el[name], r0.T @ fix @ r0 @ j.rotation, j.translation)
            axes[k] = fix @ a
            _report(notices, f"wheel joint '{name}': axis tilted {tilt * 1e3:.3f} mrad from the "
                             f'axle {np.round(target, 6).tolist()} (rounded rpy); squared up')
    return DiffDrive.from_wheels(centres, axes, radii, (wheel_joints[0], wheel_joints[1]))


def _primitive_box(link: ET.Element) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Return (size, R, p) of the solid box with the link's mass and inertia, or None."""
    inertial = link.find('inertial')
    if inertial is None or inertial.find('mass') is None:
        return None
    m = float(inertial.find('mass').get('value', 0.0))
    el = inertial.find('inertia')
    if not m > 0.0 or el is None:
        return None
    g = {k: float(el.get(k, 0.0)) for k in ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')}
    inertia = np.array([[g['ixx'], g['ixy'], g['ixz']], [g['ixy'], g['iyy'], g['iyz']],
                        [g['ixz'], g['iyz'], g['izz']]])
    lam, vec = np.linalg.eigh(inertia)
    if np.linalg.det(vec) < 0.0:
        vec[:, 0] = -vec[:, 0]
    total = lam.sum()
    edges = np.sqrt(np.maximum(6.0 * (total - 2.0 * lam) / m, MIN_BOX_EDGE ** 2))
    rot, pos = _origin(inertial)
    return edges, rot @ vec, pos


def _meshes(tree: ET.Element, base_dir: str, check: bool, missing: str,
            notices: List[str]) -> None:
    """Make mesh references absolute; with ``check`` handle missing files per ``missing``."""
    for link in tree.findall('link'):
        for kind in ('visual', 'collision'):
            for el in list(link.findall(kind)):
                mesh = el.find('geometry/mesh')
                if mesh is None or not mesh.get('filename'):
                    continue
                uri = mesh.get('filename')
                path = resolve_uri(uri, base_dir)
                if path is not None:
                    mesh.set('filename', os.path.abspath(path))
                if not check or (path is not None and os.path.isfile(path)):
                    continue
                why = (f'no such file {path!r}' if path is not None else
                       'cannot resolve it (package not in the ament index nor in a folder above '
                       'the URDF; relative name without a folder)')
                where = f"mesh {uri!r} of link '{link.get('name')}' ({kind})"
                if missing != 'primitive':
                    raise ModelError(f'{where}: {why}', 'robot_description_file')
                link.remove(el)
                if kind == 'visual':
                    _report(notices, f'{where}: {why}; visual dropped')
                    continue
                box = _primitive_box(link)
                if box is None:
                    _report(notices, f'{where}: {why}; massless link: collision dropped')
                    continue
                size, rot, pos = box
                col = ET.SubElement(link, 'collision')
                ET.SubElement(col, 'origin', xyz=_fmt(pos), rpy=_fmt(matrix_rpy(rot)))
                ET.SubElement(ET.SubElement(col, 'geometry'), 'box', size=_fmt(size))
                _report(notices, f'{where}: {why}; collision replaced by the box '
                                 f'{np.round(size, 4).tolist()} m of the link inertia')


def description_source(robot_description: str, robot_description_file: str,
                       default: str) -> str:
    """
    Return what to load: the URDF text if given, else the file, else ``default`` (a path).

    The nodes' parameters ``robot_description`` (the text, as robot_state_publisher publishes
    it) and ``robot_description_file`` (a path or ``package://`` URI).
    """
    return robot_description or robot_description_file or default


def locked_joint_map(names: Sequence[str],
                     positions: Sequence[float]) -> Dict[str, Optional[float]]:
    """
    Return ``locked_joints`` as :func:`load_description` takes it, from the nodes' two arrays.

    names: the ``locked_joints`` parameter; positions: ``locked_joint_positions`` [rad or m],
    one per name or [] (each at 0, or its nearest limit when 0 is outside the limits: None).
    """
    names = list(names)
    positions = list(positions)
    if positions and len(positions) != len(names):
        raise ModelError(f'locked_joint_positions: needs one value per entry of locked_joints '
                         f'({len(names)}) or none, got {len(positions)}',
                         'locked_joint_positions')
    if len(set(names)) != len(names):
        raise ModelError(f'locked_joints: names must be unique, got {names}', 'locked_joints')
    return {n: (float(positions[i]) if positions else None) for i, n in enumerate(names)}


def load_description(source: str, wheel_joints: Sequence[str] = (),
                     arm_joints: Optional[Sequence[str]] = None,
                     ee_frame: Optional[str] = None,
                     locked_joints: Optional[Mapping[str, Optional[float]]] = None,
                     wheel_radius: Optional[float] = None, base_dir: Optional[str] = None,
                     check_meshes: bool = False,
                     missing_meshes: str = 'error') -> RobotDescription:
    """
    Load and prepare a robot description; see the module docstring.

    source: a URDF path (or ``package://``/``file://`` URI) or the URDF text. wheel_joints
    (right, left) or (); arm_joints in chain order (None: lock nothing, the URDF as written);
    ee_frame: the tool frame (``DEFAULT_EE_FRAME`` falls back to the last arm link when the file
    has none; None: no tool frame); locked_joints: joint -> position [rad or m] of unlisted
    movable joints (None or absent: 0, or the nearest limit); wheel_radius [m]: overrides the
    wheels' collision radius; base_dir: the folder relative names resolve against (default: the
    file's folder; none for text); check_meshes / missing_meshes ('error' or 'primitive'): see
    the module docstring.
    """
    if missing_meshes not in MISSING_MESHES:
        raise ModelError(f'missing_meshes must be one of {MISSING_MESHES}, got '
                         f'{missing_meshes!r}', 'missing_meshes')
    tree, path, folder = _read(source, base_dir)
    if base_dir:
        folder = os.path.abspath(base_dir)
    notices: List[str] = []
    joints_el: Dict[str, ET.Element] = {}
    joints: Dict[str, JointData] = {}
    for el in tree.findall('joint'):
        j = _joint_data(el)
        if j.name in joints:
            raise ModelError(f"joint '{j.name}' is defined twice", 'robot_description_file')
        joints[j.name], joints_el[j.name] = j, el
    links_el = {lk.get('name'): lk for lk in tree.findall('link')}
    children = {j.child for j in joints.values()}
    roots = [n for n in links_el if n not in children]
    if len(roots) != 1:
        raise ModelError(f'the URDF must have one root link, found {roots}',
                         'robot_description_file')
    root_link = roots[0]
    wheel_joints = list(wheel_joints)
    listed: Dict[str, str] = {n: 'wheel_joints' for n in wheel_joints}
    for n in arm_joints or ():
        listed.setdefault(n, 'arm_joints')
    for name, param in listed.items():
        if name not in joints:
            raise ModelError(f"joint '{name}' is not in the URDF {path or '(text)'}", param)
        if not joints[name].movable:
            raise ModelError(f"joint '{name}' is of type '{joints[name].type}', not an actuated "
                             '1-DOF joint', param)
    locked: Dict[str, float] = {}
    if arm_joints is not None:
        locked = _lock_positions(joints, listed, dict(locked_joints or {}), notices)
        for name, q in locked.items():
            _lock(joints_el[name], joints[name], q)
    elif locked_joints:
        raise ModelError('locked_joints needs arm_joints (the joints that are not locked)',
                         'locked_joints')
    drive = None
    if len(wheel_joints) == 2:
        drive = _wheels(root_link, joints, joints_el, links_el, wheel_joints, wheel_radius,
                        notices)
    elif wheel_joints:
        raise ModelError(f'wheel_joints: need 2 (right, left) or 0, got {wheel_joints}',
                         'wheel_joints')
    frame = ee_frame
    if ee_frame is not None and ee_frame not in links_el and ee_frame not in joints:
        if ee_frame == DEFAULT_EE_FRAME and arm_joints:
            frame = joints[list(arm_joints)[-1]].child
            _report(notices, f"no frame '{DEFAULT_EE_FRAME}' in the URDF: the tool frame is "
                             f"'{frame}', the link of the last arm joint; set ee_frame to choose")
        else:
            raise ModelError(f"ee_frame '{ee_frame}' is not a link/frame of the URDF",
                             'ee_frame')
    _meshes(tree, folder, check_meshes, missing_meshes, notices)
    return RobotDescription(text=ET.tostring(tree, encoding='unicode'), path=path,
                            base_dir=folder, root_link=root_link, joints=joints,
                            links=list(links_el), locked=locked, ee_frame=frame, drive=drive,
                            notices=notices, tree=tree)
