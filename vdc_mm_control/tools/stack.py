"""
``vdc_stack``: start a whole stack from its description, without ``ros2 launch``.

Example (the simulated stack on the seed's scenario, with a GUI)::

    vdc_stack --scenario paper_scenario.yaml --set pybullet_sim.gui=true

Ctrl-C stops every node (in reverse start order) and waits for them.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from typing import IO, List, Optional, Sequence

from vdc_mm_control.errors import VdcMmError
from vdc_mm_control.params.rcl_yaml import read_parameter_file
from vdc_mm_control.ros_common import DUMP_STACKS_SIGNAL
from vdc_mm_control.tools.stack_description import (load_stack, NodeEntry, overrides_yaml,
                                                    parse_overrides)


class StackProcesses:
    """The processes of a stack; each node's output goes to ``log_dir/<node>.log`` or ours."""

    def __init__(self, entries: Sequence[NodeEntry], log_dir: Optional[str] = None,
                 env: Optional[dict] = None) -> None:
        self.entries = list(entries)
        self.log_dir = log_dir
        self.env = dict(os.environ if env is None else env)
        self.procs: List[subprocess.Popen] = []
        self._logs: List[IO] = []

    def start(self, count: Optional[int] = None) -> None:
        """Start the next ``count`` nodes (default: all the others), in order."""
        todo = self.entries[len(self.procs):]
        for entry in todo[:count] if count is not None else todo:
            args = [sys.executable, '-u', '-m', entry.module, *entry.arguments, '--ros-args']
            for f in entry.param_files:
                args += ['--params-file', f]
            out = None
            if self.log_dir:
                os.makedirs(self.log_dir, exist_ok=True)
                out = open(os.path.join(self.log_dir, f'{entry.executable}.log'), 'w')
                self._logs.append(out)
            self.procs.append(subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT
                                               if out else None, env=self.env,
                                               start_new_session=True))

    def failed(self) -> List[str]:
        """Return the names of nodes that already exited (a stack node should not)."""
        return [f'{e.executable} (exit {p.returncode})' for e, p in zip(self.entries, self.procs)
                if p.poll() is not None]

    @property
    def names(self) -> List[str]:
        """Return the executables of the stack, in start order."""
        return [e.executable for e in self.entries]

    def stop(self, timeout: float = 15.0) -> List[int]:
        """
        SIGINT every node, last started first; return the exit codes (killed: -9).

        A node still running ``timeout`` s after the SIGINT is asked for its threads' Python
        stacks (``DUMP_STACKS_SIGNAL``: they go to its log), then killed with its group.
        """
        codes: List[int] = []
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        for entry, proc in reversed(list(zip(self.entries, self.procs))):
            try:
                proc.wait(timeout=max(deadline - time.monotonic(), 0.0))
            except subprocess.TimeoutExpired:
                proc.send_signal(DUMP_STACKS_SIGNAL)
                try:
                    proc.wait(timeout=1.0)
                    outcome = 'it exited on its own'
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
                    outcome = 'killed'
                where = (os.path.join(self.log_dir, f'{entry.executable}.log') if self.log_dir
                         else 'its output')
                print(f'vdc_stack: {entry.executable} did not stop within {timeout:.0f} s of '
                      f"SIGINT: {outcome} (its threads' stacks are in {where})",
                      file=sys.stderr, flush=True)
            codes.append(proc.returncode)
        for f in self._logs:
            f.close()
        return list(reversed(codes))


def write_overrides(items: Sequence[str], directory: Optional[str] = None) -> Optional[str]:
    """Write ``node.param=value`` overrides to a parameter file; return its path (or None)."""
    if not items:
        return None
    fd, path = tempfile.mkstemp(prefix='vdc_overrides_', suffix='.yaml', dir=directory)
    with os.fdopen(fd, 'w') as f:
        f.write(overrides_yaml(parse_overrides(items)))
    return path


def check_stack_arguments(args: argparse.Namespace, tool: str) -> None:
    """Exit with one line naming the problem if a file or an override cannot be used."""
    try:
        parse_overrides(args.overrides)
        entries = load_stack(args.stack, args.scenario, None, args.params_files)
        for path in dict.fromkeys(p for e in entries for p in e.param_files):
            read_parameter_file(path)              # YAML and rcl's rules, as the nodes read it
    except (VdcMmError, ValueError) as exc:
        sys.exit(f'{tool}: {exc}')


def add_stack_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options shared by vdc_stack and vdc_run_scenario."""
    parser.add_argument('--stack', default='sim_stack.yaml',
                        help='stack description (path or name in the package config/)')
    parser.add_argument('--scenario', default='paper_scenario.yaml',
                        help='scenario parameter file applied to every node')
    parser.add_argument('--params-file', dest='params_files', action='append', default=[],
                        metavar='FILE', help='a node-keyed parameter file applied after the '
                        'scenario, e.g. the tuned_gains.yaml of vdc_tune (repeatable)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NODE.PARAM=VALUE', help='override a parameter (repeatable)')


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Start the stack and wait for Ctrl-C."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_stack_arguments(parser)
    args = parser.parse_args(argv)
    check_stack_arguments(args, 'vdc_stack')
    overrides = write_overrides(args.overrides)
    stack = StackProcesses(load_stack(args.stack, args.scenario, overrides, args.params_files))
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stack.start()
    print(f'vdc_stack: started {[e.executable for e in stack.entries]}; Ctrl-C stops them',
          flush=True)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        while not stack.failed():
            time.sleep(0.2)
        print(f'vdc_stack: node exited: {stack.failed()}', file=sys.stderr)
    except KeyboardInterrupt:
        pass
    codes = stack.stop()
    if overrides:
        os.unlink(overrides)
    sys.exit(0 if all(c == 0 for c in codes) else 1)


if __name__ == '__main__':
    main()
