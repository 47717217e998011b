"""
Prepare a URDF for pybullet: what pybullet would otherwise get wrong, plus the payload.

* pybullet gives a link without ``<inertial>`` a mass of 1 kg (and unit inertia); the URDF
  convention (and Pinocchio) is massless. Such links get an explicit zero inertial here.
* ``payload_mass`` > 0 adds a link ``sim_payload`` (a solid sphere of radius 1 cm, no collision)
  on a fixed joint at the origin of ``payload_link``: an unmodelled, rigidly attached mass.
* Relative mesh file names are made absolute, since the prepared copy lives elsewhere.
* ``sphere_wheel_joints``: the collision cylinders of these joints' child links are replaced by
  spheres of the same radius. A rigid cylinder on a plane touches it at its two rims; Bullet then
  splits the load between the rims arbitrarily (16 N / 13 N measured on the two wheels of the
  symmetric default robot) and the robot yaws when both wheels get the same torque. A sphere
  touches at one point below the axle: the same rolling radius, a determinate load.

The source file is never modified; :func:`prepare_urdf` returns new URDF text.
"""

from __future__ import annotations

import os
from typing import Sequence
import xml.etree.ElementTree as ET

PAYLOAD_LINK = 'sim_payload'
PAYLOAD_RADIUS = 0.01


def _zero_inertial() -> ET.Element:
    inertial = ET.Element('inertial')
    ET.SubElement(inertial, 'origin', xyz='0 0 0', rpy='0 0 0')
    ET.SubElement(inertial, 'mass', value='0')
    ET.SubElement(inertial, 'inertia', ixx='0', ixy='0', ixz='0', iyy='0', iyz='0', izz='0')
    return inertial


def prepare_urdf(path: str, payload_mass: float = 0.0, payload_link: str = 'ee_link',
                 sphere_wheel_joints: Sequence[str] = ()) -> str:
    """
    Return the URDF text of ``path`` made safe for pybullet, with the optional payload.

    Raises ValueError if ``payload_mass`` is negative, ``payload_link`` does not exist or a
    joint of ``sphere_wheel_joints`` is missing or has no collision cylinder.
    """
    if payload_mass < 0.0:
        raise ValueError(f'payload_mass must be >= 0, got {payload_mass}')
    tree = ET.parse(path)
    robot = tree.getroot()
    base_dir = os.path.dirname(os.path.abspath(path))
    links = {link.get('name'): link for link in robot.findall('link')}
    for link in links.values():
        if link.find('inertial') is None:
            link.insert(0, _zero_inertial())
    for mesh in robot.iter('mesh'):
        fn = mesh.get('filename', '')
        if fn and '://' not in fn and not os.path.isabs(fn):
            mesh.set('filename', os.path.join(base_dir, fn))
    joints = {j.get('name'): j for j in robot.findall('joint')}
    for name in sphere_wheel_joints:
        joint = joints.get(name)
        if joint is None:
            raise ValueError(f'wheel joint {name!r} is not a joint of {path}')
        link = links[joint.find('child').get('link')]
        cylinders = [g for col in link.findall('collision') for g in col.iter('cylinder')]
        if not cylinders:
            raise ValueError(f'wheel joint {name!r}: its link has no collision cylinder')
        for cyl in cylinders:
            cyl.tag = 'sphere'
            radius = cyl.get('radius')
            cyl.attrib.clear()
            cyl.set('radius', radius)
    if payload_mass > 0.0:
        if payload_link not in links:
            raise ValueError(f'payload_link {payload_link!r} is not a link of {path}')
        i = 0.4 * payload_mass * PAYLOAD_RADIUS ** 2
        link = ET.SubElement(robot, 'link', name=PAYLOAD_LINK)
        inertial = ET.SubElement(link, 'inertial')
        ET.SubElement(inertial, 'origin', xyz='0 0 0', rpy='0 0 0')
        ET.SubElement(inertial, 'mass', value=repr(float(payload_mass)))
        ET.SubElement(inertial, 'inertia', ixx=repr(i), ixy='0', ixz='0', iyy=repr(i), iyz='0',
                      izz=repr(i))
        joint = ET.SubElement(robot, 'joint', name=PAYLOAD_LINK + '_joint', type='fixed')
        ET.SubElement(joint, 'parent', link=payload_link)
        ET.SubElement(joint, 'child', link=PAYLOAD_LINK)
        ET.SubElement(joint, 'origin', xyz='0 0 0', rpy='0 0 0')
    return ET.tostring(robot, encoding='unicode')
