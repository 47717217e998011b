"""Start package nodes as real processes and talk to them from a real rclpy node in the test."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import threading
import time
from typing import Any, Callable, Dict, Iterable, List, Optional

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def format_param(value: Any) -> str:
    """Format a Python value for ``-p name:=value`` (YAML syntax)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(format_param(v) for v in value) + ']'
    if isinstance(value, str):
        return "'" + value + "'" if value == '' or any(c in value for c in ' ,[]:') else value
    return str(value)


def can_use_fifo() -> bool:
    """Return whether this user may run threads under SCHED_FIFO at priority 10 or more."""
    try:
        return os.sched_get_priority_max(os.SCHED_FIFO) >= 10 and (
            os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= 10)
    except (AttributeError, OSError):
        return False


def policies(pid: int) -> List[tuple]:
    """Return (scheduling policy, priority) of every thread of process ``pid`` (from /proc)."""
    tids = [int(t) for t in os.listdir(f'/proc/{pid}/task')]
    return [(os.sched_getscheduler(t), os.sched_getparam(t).sched_priority) for t in tids]


class NodeProcess:
    """
    A package node (``vdc_mm_control.nodes.<module>``) running as a subprocess.

    Output (stdout+stderr) is collected in ``output``. ``stop()`` sends SIGINT (like Ctrl-C) and
    returns the exit code; a process that does not exit within the timeout is killed and
    reported. Use as a context manager so nothing is left running.
    """

    def __init__(self, module: str, params: Optional[Dict[str, Any]] = None,
                 params_files: Iterable[str] = (), remaps: Optional[Dict[str, str]] = None,
                 extra_args: Iterable[str] = (), env: Optional[Dict[str, str]] = None,
                 command: Optional[List[str]] = None) -> None:
        if command is None:
            command = [sys.executable, '-u', '-m', f'vdc_mm_control.nodes.{module}']
        args = list(command) + list(extra_args) + ['--ros-args']
        for f in params_files:
            args += ['--params-file', str(f)]
        for k, v in (params or {}).items():
            args += ['-p', f'{k}:={format_param(v)}']
        for k, v in (remaps or {}).items():
            args += ['-r', f'{k}:={v}']
        self.args = args
        self.env = dict(os.environ)
        self.env.setdefault('PYTHONPATH', REPO)
        if env:
            self.env.update(env)
        self.proc: Optional[subprocess.Popen] = None
        self._lines: List[str] = []
        self._reader: Optional[threading.Thread] = None

    def start(self) -> 'NodeProcess':
        """Start the process."""
        self.proc = subprocess.Popen(self.args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     env=self.env, cwd=REPO, text=True, bufsize=1,
                                     start_new_session=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        return self

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stdout is not None
        for line in self.proc.stdout:
            self._lines.append(line)

    @property
    def output(self) -> str:
        """Everything the process printed so far."""
        return ''.join(self._lines)

    def running(self) -> bool:
        """Whether the process is still alive."""
        return self.proc is not None and self.proc.poll() is None

    def wait(self, timeout: float = 10.0) -> int:
        """Wait for the process to exit by itself and return its exit code."""
        assert self.proc is not None
        rc = self.proc.wait(timeout=timeout)
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        return rc

    def wait_for_output(self, text: str, timeout: float = 10.0) -> bool:
        """Wait until ``text`` appears in the output."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output:
                return True
            if not self.running():
                return text in self.output
            time.sleep(0.05)
        return False

    def stop(self, timeout: float = 10.0, sig: int = signal.SIGINT) -> int:
        """Send ``sig`` (default SIGINT) and return the exit code; kill if it hangs."""
        if self.proc is None:
            return 0
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5.0)
                raise AssertionError(f'node did not stop within {timeout} s:\n{self.output}')
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        return self.proc.returncode

    def __enter__(self) -> 'NodeProcess':
        return self.start()

    def __exit__(self, *exc) -> None:
        if self.running():
            try:
                self.stop()
            except AssertionError:
                pass


class TestNode:
    """A real rclpy node inside the test process, with helpers to wait for messages."""

    __test__ = False  # not a pytest test class

    def __init__(self, context, name: str = 'test_probe') -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        self.context = context
        self.node = Node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.received: Dict[str, list] = {}

    def subscribe(self, msg_type, topic: str, qos=None) -> list:
        """Subscribe and collect messages into the returned list."""
        from vdc_mm_control.ros_common import qos as q
        bucket = self.received.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, bucket.append,
                                      qos if qos is not None else q.STATE_PUB)
        return bucket

    def publisher(self, msg_type, topic: str, qos=None):
        """Create a publisher."""
        from vdc_mm_control.ros_common import qos as q
        return self.node.create_publisher(msg_type, topic, qos if qos is not None else q.COMMAND)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
        """Process callbacks until ``predicate()`` is true; return whether it became true."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def call(self, srv_type, name: str, request, timeout: float = 10.0,
             resend_every: Optional[float] = None):
        """
        Call the service ``name`` and return its response (AssertionError after ``timeout`` s).

        ``wait_for_service`` returns once the server reads requests, which can be before it has
        matched this client's response reader; Fast DDS then drops the response (seen once in
        CI, under load). ``resend_every`` (s) sends the request again while no response came:
        for requests that may run twice (reads, setting the same values), never for triggers.
        """
        client = self.node.create_client(srv_type, name)
        try:
            assert client.wait_for_service(timeout_sec=timeout), f'no service {name}'
            deadline = time.monotonic() + timeout
            futures = []
            while time.monotonic() < deadline:
                futures.append(client.call_async(request))
                wait = resend_every if resend_every is not None else timeout
                if self.spin_until(lambda: any(f.done() for f in futures),
                                   min(wait, max(0.0, deadline - time.monotonic()))):
                    return next(f for f in futures if f.done()).result()
                if resend_every is None:
                    break
            raise AssertionError(f'no response from {name} in {timeout} s '
                                 f'({len(futures)} request(s) sent)')
        finally:
            self.node.destroy_client(client)

    def wait_for_subscribers(self, publisher, count: int = 1, timeout: float = 10.0) -> bool:
        """Wait until ``publisher`` has matched ``count`` subscriptions."""
        return self.spin_until(lambda: publisher.get_subscription_count() >= count, timeout)

    def close(self) -> None:
        """Destroy the node and executor."""
        self.executor.shutdown()
        self.node.destroy_node()
