"""
Generate test URDFs: serial arms with mixed axes, non-DH placements, zero-mass and fixed links.

Used by the model/oracle tests and by benchmarks/bench_vdc_step.py. All numbers are drawn from a
seeded generator, so every test model is reproducible but none is tuned by hand.
"""

import os
import tempfile
from typing import Optional, Sequence

import numpy as np


def _inertial(rng: np.random.Generator, mass: float) -> str:
    if mass == 0.0:
        return ''
    dims = rng.uniform(0.02, 0.2, 3)
    ixx = mass / 12 * (dims[1] ** 2 + dims[2] ** 2)
    iyy = mass / 12 * (dims[0] ** 2 + dims[2] ** 2)
    izz = mass / 12 * (dims[0] ** 2 + dims[1] ** 2)
    xyz = rng.uniform(-0.08, 0.08, 3)
    rpy = rng.uniform(-np.pi, np.pi, 3)
    return (f'<inertial><origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>')


def _v(x: Sequence[float]) -> str:
    return ' '.join(f'{float(a):.17g}' for a in x)


def _axis(rng: np.random.Generator, kind: str) -> np.ndarray:
    if kind == 'x':
        return np.array([1.0, 0.0, 0.0])
    if kind == 'y':
        return np.array([0.0, 1.0, 0.0])
    if kind == 'z':
        return np.array([0.0, 0.0, 1.0])
    if kind == '-y':
        return np.array([0.0, -1.0, 0.0])
    a = rng.normal(size=3)
    return a / np.linalg.norm(a)


def _chain(rng: np.random.Generator, parent: str, n: int, prefix: str,
           axes: Sequence[str], zero_mass: Sequence[int], prismatic: Sequence[int],
           payload: bool, non_dh: bool, dynamics: bool) -> str:
    out = []
    for i in range(n):
        link = f'{prefix}link_{i + 1}'
        mass = 0.0 if i in zero_mass else float(rng.uniform(0.2, 2.0))
        out.append(f'<link name="{link}">{_inertial(rng, mass)}</link>')
        xyz = rng.uniform(-0.15, 0.15, 3) if non_dh else np.array([0.0, 0.0, 0.2])
        rpy = rng.uniform(-np.pi, np.pi, 3) if non_dh else np.zeros(3)
        jtype = 'prismatic' if i in prismatic else ('continuous' if i % 4 == 3 else 'revolute')
        lim = '' if jtype == 'continuous' else (
            f'<limit lower="-2.5" upper="2.5" effort="{rng.uniform(5, 50):.3f}" velocity="5"/>')
        dyn = (f'<dynamics damping="{rng.uniform(0, 0.2):.4f}" '
               f'friction="{rng.uniform(0, 0.1):.4f}"/>') if dynamics else ''
        out.append(
            f'<joint name="{prefix}joint_{i + 1}" type="{jtype}"><parent link="{parent}"/>'
            f'<child link="{link}"/><origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>'
            f'<axis xyz="{_v(_axis(rng, axes[i % len(axes)]))}"/>{lim}{dyn}</joint>')
        parent = link
    if payload:
        out.append(f'<link name="{prefix}payload">{_inertial(rng, 0.7)}</link>')
        out.append(f'<joint name="{prefix}payload_joint" type="fixed"><parent link="{parent}"/>'
                   f'<child link="{prefix}payload"/><origin xyz="0.05 0.02 0.1" rpy="0.3 0 1"/>'
                   '</joint>')
    out.append(f'<link name="{prefix}ee_link"/>')
    out.append(f'<joint name="{prefix}ee_joint" type="fixed"><parent link="{parent}"/>'
               f'<child link="{prefix}ee_link"/><origin xyz="0 0 0.1" rpy="0 0 0"/></joint>')
    return '\n'.join(out)


def serial_arm_urdf(n: int = 6, seed: int = 0, axes: Sequence[str] = ('z', 'y', 'x', 't', '-y'),
                    zero_mass: Sequence[int] = (2,), prismatic: Sequence[int] = (),
                    payload: bool = True, non_dh: bool = True, dynamics: bool = True) -> str:
    """
    Return a fixed-base serial arm: joints arm_joint_1..n on root link 'world_base'.

    axes cycle through x/y/z/'t' (random tilted)/'-y'; zero_mass: 0-based link indices with no
    <inertial>; prismatic: 0-based joint indices that are prismatic; every 4th joint is
    continuous; a fixed payload link and a zero-mass ee_link are attached to the last link.
    """
    rng = np.random.default_rng(seed)
    body = _chain(rng, 'world_base', n, 'arm_', axes, zero_mass, prismatic, payload, non_dh,
                  dynamics)
    return (f'<?xml version="1.0"?>\n<robot name="arm{n}">\n'
            f'<link name="world_base">{_inertial(rng, 1.0)}</link>\n{body}\n</robot>\n')


def mobile_urdf(n_arm: int = 3, seed: int = 0, axle_offset: Sequence[float] = (0.08, 0.0, -0.04),
                track: float = 0.3, radius: float = 0.06, axes: Sequence[str] = ('z', 'y', 'y'),
                zero_mass: Sequence[int] = (), payload: bool = True, non_dh: bool = False,
                left_axis_negative: bool = False, dynamics: bool = True) -> str:
    """
    Return a differential-drive mobile manipulator whose base_link origin is off the axle.

    The axle mid-point is at axle_offset in base_link; wheel joints 'wheel_right_joint' /
    'wheel_left_joint' (rpy -pi/2 so z points to +y; left_axis_negative flips the left wheel
    axis to -y with rpy +pi/2), a caster on a fixed joint, and an arm arm_joint_1..n_arm.
    """
    rng = np.random.default_rng(seed)
    ox, oy, oz = axle_offset
    b = track / 2
    parts = [f'<?xml version="1.0"?>\n<robot name="mobile{n_arm}">',
             f'<link name="base_link">{_inertial(rng, 4.0)}</link>']
    for side, y in (('right', -b), ('left', b)):
        rpy = '1.5707963267948966 0 0' if (side == 'left' and left_axis_negative) else \
            '-1.5707963267948966 0 0'
        dyn = '<dynamics damping="0.02" friction="0.03"/>' if dynamics else ''
        parts.append(f'<link name="wheel_{side}_link">{_inertial(rng, 0.3)}'
                     f'<collision><geometry><cylinder radius="{radius}" length="0.03"/>'
                     '</geometry></collision></link>')
        parts.append(f'<joint name="wheel_{side}_joint" type="continuous">'
                     f'<parent link="base_link"/><child link="wheel_{side}_link"/>'
                     f'<origin xyz="{ox} {oy + y} {oz}" rpy="{rpy}"/><axis xyz="0 0 1"/>'
                     f'<limit effort="3" velocity="20"/>{dyn}</joint>')
    parts.append(f'<link name="caster_link">{_inertial(rng, 0.1)}</link>')
    parts.append('<joint name="caster_joint" type="fixed"><parent link="base_link"/>'
                 '<child link="caster_link"/><origin xyz="-0.25 0 -0.08" rpy="0 0 0"/></joint>')
    parts.append(_chain(rng, 'base_link', n_arm, 'arm_', axes, zero_mass, (), payload, non_dh,
                        dynamics))
    parts.append('</robot>\n')
    return '\n'.join(parts)


def write_urdf(text: str, directory: Optional[str] = None, name: str = 'robot.urdf') -> str:
    """Write URDF text to a file (a new temporary directory by default); return its path."""
    directory = directory or tempfile.mkdtemp(prefix='vdc_urdf_')
    path = os.path.join(directory, name)
    with open(path, 'w', encoding='utf-8') as fh:
        fh.write(text)
    return path
