"""
The stack's nodes in one process on one executor, as a component container would hold them.

:func:`create_nodes` builds the nodes of a stack description in the calling process, in the
default rclpy context, each with the parameters its own process would have (its files in order;
the union of the stack's files is registered as the process's sources and every node picks its
sections, as docs/parameters.md describes). The simulator's own wait-set loop needs a process of
its own, so here it steps inside its command callback (``lockstep_loop: executor``). Messages
still go through the middleware (rclpy has no intra-process transport): what one process saves
is the context switches and the wake-ups between processes. Used by ``vdc_run_scenario
--single-process``; the separate-process stack stays the default.
"""

from __future__ import annotations

import importlib
from typing import List, Sequence

from vdc_mm_control.params.rcl_yaml import Section
from vdc_mm_control.params.resolver import load_sources
from vdc_mm_control.ros_common.params import use_startup_sources  # noqa: F401 (re-export)
from vdc_mm_control.tools.stack_description import NodeEntry

#: Node classes by executable (module, class).
NODE_CLASSES = {
    'pybullet_sim': ('vdc_mm_control.nodes.pybullet_sim', 'PybulletSim'),
    'vdc_controller': ('vdc_mm_control.nodes.vdc_controller', 'VdcControllerNode'),
    'trajectory_node': ('vdc_mm_control.nodes.trajectory_node', 'TrajectoryNode'),
}


def ros_arguments(entries: Sequence[NodeEntry]) -> List[str]:
    """
    Return ``--ros-args --params-file ...`` with every file of the stack once.

    Each node's own files first (a node's file holds only its section), then the files several
    nodes share (the scenario, the overrides) in their order: every node then sees its own file
    before the shared ones, as on its own command line.
    """
    count: dict = {}
    for e in entries:
        for f in e.param_files:
            count[f] = count.get(f, 0) + 1
    own = [f for e in entries for f in e.param_files if count[f] == 1]
    shared: List[str] = []
    for e in entries:
        shared += [f for f in e.param_files if count[f] > 1 and f not in shared]
    files = own + shared
    out = ['--ros-args']
    for f in files:
        out += ['--params-file', f]
    return out


def register_sources(entries: Sequence[NodeEntry]) -> None:
    """Register the stack's parameter files (and the in-process simulator loop) for the nodes."""
    args = ros_arguments(entries)
    loaded = load_sources(args[2::2])
    loaded.append([Section('/pybullet_sim', 'the single-process stack',
                           [('lockstep_loop', 'executor', 0)])])
    use_startup_sources(loaded)


def create_nodes(entries: Sequence[NodeEntry]) -> list:
    """Create the nodes of ``entries`` in order (rclpy must be initialised); return them."""
    nodes = []
    for e in entries:
        if e.executable not in NODE_CLASSES:
            raise ValueError(f'{e.executable} cannot run in process (only {sorted(NODE_CLASSES)})')
        module, cls = NODE_CLASSES[e.executable]
        nodes.append(getattr(importlib.import_module(module), cls)())
    return nodes


def stop_nodes(nodes: Sequence) -> None:
    """Stop the nodes safely, last created first (zero efforts, last messages); keep them."""
    for node in reversed(list(nodes)):
        stop = getattr(node, 'shutdown_safely', None)
        if callable(stop):
            stop()


def destroy_nodes(nodes: Sequence) -> None:
    """Destroy the nodes, last created first (after their executor was shut down)."""
    for node in reversed(list(nodes)):
        node.destroy_node()
