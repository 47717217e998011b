"""
The latest measured state of a fixed list of joints, merged by name (no ROS imports).

On hardware ``/joint_states`` comes from two drivers (wheels, arm), each with its own stamps; a
message may carry any subset of the joints, in any order, plus joints of others (ignored). Each
joint keeps its own sample stamp [s, the source's clock] and the wall-clock time [s, monotonic]
at which it was received, so staleness can be judged on both clocks.
"""

from __future__ import annotations

import math
from typing import Callable, List, Optional, Sequence

import numpy as np

from vdc_mm_control.errors import MessageError


class JointStateBuffer:
    """
    Position [rad or m], velocity, effort, sample stamp and receive time per joint.

    A sample whose arrays have inconsistent lengths, or with a non-finite position/velocity for
    one of our joints, is rejected whole (:class:`MessageError`) and nothing is updated.
    """

    def __init__(self, names: Sequence[str]) -> None:
        """Track the joints ``names`` (none received yet)."""
        self.names = list(names)
        if len(set(self.names)) != len(self.names):
            raise ValueError(f'joint names must be unique: {self.names}')
        self._index = {n: i for i, n in enumerate(self.names)}
        n = len(self.names)
        self.position = np.zeros(n)
        self.velocity = np.zeros(n)
        self.effort = np.zeros(n)
        self.stamp = np.full(n, -math.inf)   # per joint, the sample stamp [s]
        self.wall = np.full(n, -math.inf)    # per joint, when it was received [s, monotonic]

    def merge(self, names: Sequence[str], position: Sequence[float], velocity: Sequence[float],
              effort: Sequence[float], stamp: float, wall: float = math.nan,
              on_went_back: Optional[Callable[[float], None]] = None) -> List[int]:
        """
        Merge one sample; return the indices of our joints it carried.

        ``effort`` may be empty. Raises MessageError (naming the problem) for inconsistent lengths,
        a duplicate joint name, a non-finite stamp or a non-finite position/velocity of ours;
        nothing is changed then.

        Each source stamps its own joints in increasing order: a valid sample older than the
        newest earlier sample of one of its joints means that its source restarted (a new
        simulation, a rebooted driver). It first calls ``on_went_back`` with that earlier stamp
        (which may :meth:`forget`), then is merged. Joints of different sources may well arrive
        out of order: only the sample's own joints are compared.
        """
        k = len(names)
        if len(position) != k or len(velocity) != k:
            raise MessageError(
                f'{k} names but {len(position)} positions and {len(velocity)} velocities')
        if len(effort) not in (0, k):
            raise MessageError(f'{k} names but {len(effort)} efforts')
        if len(set(names)) != k:
            dup = sorted({n for n in names if list(names).count(n) > 1})
            raise MessageError(f'joint names listed twice: {dup}')
        if not math.isfinite(stamp):
            raise MessageError(f'non-finite stamp {stamp}')
        hits = []
        for j, name in enumerate(names):
            i = self._index.get(name)
            if i is not None:
                if not (math.isfinite(position[j]) and math.isfinite(velocity[j])):
                    raise MessageError(f'non-finite state for joint {name!r}')
                hits.append((i, j))
        if on_went_back is not None and hits:
            newest = max(self.stamp[i] for i, _ in hits)
            if math.isfinite(newest) and stamp < newest - 1e-9:
                on_went_back(float(newest))
        has_effort = len(effort) == k
        for i, j in hits:
            self.position[i] = position[j]
            self.velocity[i] = velocity[j]
            e = effort[j] if has_effort else 0.0
            self.effort[i] = e if math.isfinite(e) else 0.0
            self.stamp[i] = stamp
            self.wall[i] = wall
        return [i for i, _ in hits]

    def complete(self, indices: Optional[Sequence[int]] = None) -> bool:
        """Return whether every joint (of ``indices``) has been received at least once."""
        st = self.stamp if indices is None else self.stamp[list(indices)]
        return bool(np.all(np.isfinite(st)))

    def oldest_stamp(self, indices: Optional[Sequence[int]] = None) -> float:
        """Return the sample stamp of the least recently updated joint (-inf if one is missing)."""
        st = self.stamp if indices is None else self.stamp[list(indices)]
        return float(np.min(st)) if len(st) else math.inf

    def newest_stamp(self, indices: Optional[Sequence[int]] = None) -> float:
        """Return the newest sample stamp (-inf if none was received)."""
        st = self.stamp if indices is None else self.stamp[list(indices)]
        return float(np.max(st)) if len(st) else -math.inf

    def oldest_wall(self, indices: Optional[Sequence[int]] = None) -> float:
        """Return the receive time of the least recently received joint (-inf if missing)."""
        w = self.wall if indices is None else self.wall[list(indices)]
        return float(np.min(w)) if len(w) else math.inf

    def missing(self) -> list:
        """Return the names of joints never received."""
        return [n for n, s in zip(self.names, self.stamp) if not math.isfinite(s)]

    def forget(self) -> None:
        """Forget every sample (after the source restarted)."""
        self.stamp[:] = -math.inf
        self.wall[:] = -math.inf
