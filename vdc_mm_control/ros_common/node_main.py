"""The one ``main()`` every node uses: init, spin, clean shutdown on Ctrl-C or SIGTERM."""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading
from typing import Callable, List, Optional

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from vdc_mm_control.errors import StartupError
from vdc_mm_control.params import COMMON, has_specs, parse_ros_arguments, specs
from vdc_mm_control.params.rcl_yaml import Section
from vdc_mm_control.params.resolver import load_sources, node_specs, resolve_specs
from vdc_mm_control.ros_common import diagnostics as diag, DUMP_STACKS_SIGNAL
from vdc_mm_control.ros_common.params import ParameterSet, use_startup_sources
from vdc_mm_control.ros_common.scheduling import apply_thread_priority

#: Exit codes: 0 clean stop, 1 runtime failure, 2 bad parameter or failed start-up.
EXIT_OK, EXIT_FAILURE, EXIT_STARTUP = 0, 1, 2


_STOP = threading.Event()


def _raise_keyboard_interrupt(signum, frame):  # noqa: ARG001 - signal handler signature
    raise KeyboardInterrupt


def _request_stop(signum, frame):  # noqa: ARG001 - signal handler signature
    _STOP.set()


def shutdown_requested() -> bool:
    """Return whether SIGINT/SIGTERM arrived (for nodes that drive their own loop)."""
    return _STOP.is_set()


#: The ``executor`` parameter every node gets (vdc_mm_control/params/common.yaml).
EXECUTOR_SPEC = next(s for s in specs(COMMON) if s.name == 'executor')
#: The ``thread_priority`` parameter every node gets (applied while ``node.real_time``).
PRIORITY_SPEC = next(s for s in specs(COMMON) if s.name == 'thread_priority')


def spec_name(factory: Callable[[], Node]) -> Optional[str]:
    """
    Return the spec file name of the node ``factory`` makes, or None if it cannot be told.

    The node modules are named after their nodes (``vdc_mm_control.nodes.vdc_controller``);
    run as ``python -m``, the factory's module is ``__main__`` and its spec names the module.
    """
    module = getattr(factory, '__module__', None) or ''
    if module == '__main__':
        spec = getattr(sys.modules.get('__main__'), '__spec__', None)
        module = getattr(spec, 'name', '') or ''
    name = module.rpartition('.')[2]
    return name if has_specs(name) else None


def check_parameters(argv: List[str], node_name: Optional[str]) -> List[List[Section]]:
    """
    Read every parameter source of the command line and check them for the node; return them.

    Every ``--params-file`` and ``-p`` is read as rcl reads it (a file rcl would refuse is
    refused here, naming the file and line); with ``node_name`` (its spec file), every value
    the node would take from them is checked (type, range, length; unknown names in the node's
    own section), naming the parameter and the file. Raises StartupError/ParameterError.
    """
    args = parse_ros_arguments(argv)
    loaded = load_sources(args.sources)
    if node_name is not None:
        resolve_specs(node_specs(node_name), args.fqn(node_name), loaded, strict=True,
                      label=node_name)
    return loaded


def make_executor(kind: str):
    """
    Return the executor named ``kind``: ``single`` or ``events``.

    ``events`` is rclpy's experimental EventsExecutor: about a third of the per-callback cost of
    the SingleThreadedExecutor, which is what limits the lockstep loop (docs/results.md, "Loop
    rate").
    """
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(factory: Callable[[], Node], args: Optional[List[str]] = None) -> int:
    """
    Create the node from ``factory`` and spin it until Ctrl-C/SIGTERM; return the exit code.

    Signals are handled here, not by rclpy, so the context is still alive while the node's
    ``shutdown_safely()`` (if it has one) zeroes efforts, publishes a last message or switches
    torque off. During construction Ctrl-C raises KeyboardInterrupt; while spinning it sets a
    flag that the loop checks every 50 ms. A node may implement ``run(executor)`` to drive its
    own loop; it must return when :func:`shutdown_requested` or ``not rclpy.ok()``.
    :class:`StartupError` (and :class:`ParameterError`) raised by the factory is logged as fatal
    and gives exit code 2. Every node also gets the read-only parameters
    ``executor`` (``single`` | ``events``) and ``thread_priority`` (SCHED_FIFO for all its
    threads when the node's ``real_time`` attribute is true: :mod:`.scheduling`).

    Before rclpy starts, every ``--params-file`` and ``-p`` of ``args`` is checked for the
    node (:func:`check_parameters`): a wrong value in any of them exits with code 2 naming the
    parameter and the file; the node then declares its parameters with the values the
    package's resolver computed from them (``ros_common/params.py``, docs/parameters.md).
    """
    argv = list(sys.argv if args is None else args)
    faulthandler.register(DUMP_STACKS_SIGNAL, all_threads=True)
    try:
        use_startup_sources(check_parameters(argv, spec_name(factory)))
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except StartupError as exc:
        _fatal(str(exc))
        return EXIT_STARTUP
    except Exception as exc:  # noqa: B902 - rcl refuses the arguments: RCLError and others
        _fatal(f'cannot start: {exc}')
        return EXIT_STARTUP
    signal.signal(signal.SIGINT, _raise_keyboard_interrupt)
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    node: Optional[Node] = None
    executor = None
    code = EXIT_OK
    try:
        try:
            node = factory()
            kind = _common_parameter(node, EXECUTOR_SPEC)
            _schedule(node, _common_parameter(node, PRIORITY_SPEC))
        except StartupError as exc:
            _fatal(str(exc))
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
            return EXIT_STARTUP
        executor = make_executor(kind)
        executor.add_node(node)
        # While spinning, a signal only sets a flag: an exception raised from a signal handler
        # can land inside a C++ callback of the EventsExecutor or a __del__ and get lost.
        signal.signal(signal.SIGINT, _request_stop)
        signal.signal(signal.SIGTERM, _request_stop)
        runner = getattr(node, 'run', None)
        if callable(runner):
            runner(executor)
        else:
            while rclpy.ok() and not _STOP.is_set():
                executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        _fatal(str(exc))
        code = EXIT_STARTUP
    except Exception as exc:  # noqa: B902 - last line of defence: log, stop safely, exit 1
        rclpy.logging.get_logger('vdc_mm_control').fatal(f'unhandled error: {exc!r}')
        import traceback
        traceback.print_exc()
        code = EXIT_FAILURE
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if node is not None:
            stop = getattr(node, 'shutdown_safely', None)
            if callable(stop):
                try:
                    stop()
                except Exception as exc:  # noqa: B902 - still destroy the node
                    print(f'[ERROR] shutdown_safely failed: {exc!r}', file=sys.stderr)
                    code = code or EXIT_FAILURE
        if executor is not None:
            # before the node's entities go: the EventsExecutor tears its callbacks on them down
            # here (a remove_node only takes effect at a next spin, which never comes)
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _common_parameter(node: Node, spec):
    """Return the value of a common parameter, declared here unless the node declared it."""
    if node.has_parameter(spec.name):
        return node.get_parameter(spec.name).value
    return ParameterSet(node, (spec,))[spec.name]


def _schedule(node: Node, priority: int) -> None:
    """
    Apply ``thread_priority`` when the node says it runs in real time (``real_time``).

    Said in the log and, for a node with ``diagnostics``, in a ``scheduling`` status: OK with
    SCHED_FIFO, OK with normal scheduling asked for (``thread_priority`` 0), WARN when a
    real-time node could not have it.
    """
    if not getattr(node, 'real_time', False):
        return
    if priority <= 0:
        status = (diag.OK, 'normal scheduling (thread_priority 0)')
        node.get_logger().info('thread_priority 0: normal scheduling')
    else:
        why = apply_thread_priority(priority)
        if why is None:
            status = (diag.OK, f'SCHED_FIFO priority {priority}')
            node.get_logger().info(f'real-time scheduling: SCHED_FIFO priority {priority}')
        else:
            status = (diag.WARN, f'normal scheduling ({why})')
            node.get_logger().warning(f'thread_priority {priority}: {why}; normal scheduling')
    tasks = getattr(node, 'diagnostics', None)
    if isinstance(tasks, diag.Diagnostics):
        tasks.add_task('scheduling', lambda: (*status, {'thread_priority': priority}))


def _fatal(message: str) -> None:
    try:
        rclpy.logging.get_logger('vdc_mm_control').fatal(message)
    except Exception:  # noqa: B902 - logging is not up: stderr below still says it
        pass
    print(f'[FATAL] {message}', file=sys.stderr, flush=True)


def main_for(factory: Callable[[], Node]) -> Callable[[Optional[List[str]]], None]:
    """Return a console-script ``main(args=None)`` running ``factory``; exits with its code."""
    def main(args: Optional[List[str]] = None) -> None:
        sys.exit(run_node(factory, args if args is not None else sys.argv))
    return main
