"""``StackProcesses``: nodes started as processes, stopped with SIGINT, a stuck one killed."""

import dataclasses
import os
import pathlib
import time

from vdc_mm_control.tools.stack import StackProcesses
from vdc_mm_control.tools.stack_description import NodeEntry

HERE = pathlib.Path(__file__).resolve().parent


@dataclasses.dataclass
class ModuleEntry(NodeEntry):
    """A stack entry running a module of the test directory."""

    test_module: str = ''

    @property
    def module(self) -> str:
        return self.test_module


def _env():
    env = dict(os.environ)
    env['PYTHONPATH'] = str(HERE) + os.pathsep + env.get('PYTHONPATH', '')
    return env


def _wait_for(path, text, timeout=30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text():
            return True
        time.sleep(0.1)
    return False


def test_a_node_that_does_not_stop_leaves_its_stacks_and_is_killed(tmp_path, capfd):
    stack = StackProcesses([ModuleEntry('stuck_node', test_module='stuck_node')],
                           log_dir=str(tmp_path), env=_env())
    stack.start()
    log = tmp_path / 'stuck_node.log'
    try:
        assert _wait_for(log, 'stuck_node ready'), log.read_text() if log.exists() else ''
    finally:
        t0 = time.monotonic()
        codes = stack.stop(timeout=2.0)
    assert codes == [-9]
    assert 2.0 <= time.monotonic() - t0 < 10.0
    text = log.read_text()
    # faulthandler's dump: the main thread's stack, down to the call that did not return
    assert 'Current thread' in text and 'in shutdown_safely' in text, text
    assert 'stuck_node did not stop within 2 s of SIGINT' in capfd.readouterr().err
