"""Test-wide setup: DDS isolation per test process, repo on the path, rclpy helpers."""

import os
import pathlib
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent

# Each test process gets its own DDS domain (kept if the caller set one) and localhost discovery,
# so parallel runs and other machines never see our topics. Subprocess nodes inherit this.
os.environ.setdefault('ROS_DOMAIN_ID', str(110 + os.getpid() % 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
_pp = os.environ.get('PYTHONPATH', '')
if str(REPO) not in _pp.split(os.pathsep):
    os.environ['PYTHONPATH'] = str(REPO) + (os.pathsep + _pp if _pp else '')


@pytest.fixture
def short_gil_slices():
    """Switch Python threads every 0.1 ms: an in-process emulator must answer within a few ms."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    yield
    sys.setswitchinterval(old)


@pytest.fixture
def ros_context():
    """Yield an initialised rclpy Context of its own, shut down after the test."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture
def ros_node(ros_context):
    """Yield a probe node (and executor) in its own context (node_process.TestNode)."""
    from node_process import TestNode
    node = TestNode(ros_context)
    try:
        yield node
    finally:
        node.close()
