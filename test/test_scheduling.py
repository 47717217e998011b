"""
``thread_priority``: SCHED_FIFO for every thread of a node that runs in real time.

Checked on real processes (the policy of the test process itself is never changed): the helper
in a child process, with and without the right to use SCHED_FIFO (CAP_SYS_NICE dropped with
``setpriv``), and the vdc_controller node over its whole life, read from /proc by its pid.
"""

import os
import resource
import shutil
import subprocess
import sys
import textwrap
import time

from node_process import NodeProcess
import pytest

pytestmark = pytest.mark.skipif(not hasattr(os, 'sched_getscheduler'), reason='Linux only')

CHILD = textwrap.dedent("""
    import os, sys, threading
    from vdc_mm_control.ros_common.scheduling import apply_thread_priority
    stop = threading.Event()
    before = threading.Thread(target=stop.wait)
    before.start()
    why = apply_thread_priority(int(sys.argv[1]))
    after = threading.Thread(target=stop.wait)
    after.start()
    rows = [(os.sched_getscheduler(int(t)), os.sched_getparam(int(t)).sched_priority)
            for t in os.listdir('/proc/self/task')]
    stop.set()
    print(repr((why, rows)))
""")


def child(priority, prefix=()):
    out = subprocess.run(list(prefix) + [sys.executable, '-c', CHILD, str(priority)],
                         capture_output=True, text=True, timeout=60, check=True)
    return eval(out.stdout.strip().splitlines()[-1])    # noqa: S307 - our own repr


def can_use_fifo():
    try:
        return os.sched_get_priority_max(os.SCHED_FIFO) >= 10 and (
            os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= 10)
    except (AttributeError, OSError):
        return False


@pytest.mark.skipif(not can_use_fifo(), reason='SCHED_FIFO not permitted for this user')
def test_every_thread_before_and_after_gets_the_priority():
    why, rows = child(10)
    assert why is None and len(rows) >= 3, rows
    assert all(r == (os.SCHED_FIFO, 10) for r in rows), rows


def test_zero_leaves_normal_scheduling_and_out_of_range_is_refused():
    why, rows = child(0)
    assert why is None and all(r[0] == os.SCHED_OTHER for r in rows), rows
    why, rows = child(100)
    assert '1-99' in why and all(r[0] == os.SCHED_OTHER for r in rows), rows


@pytest.mark.skipif(shutil.which('setpriv') is None or os.geteuid() != 0
                    or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] > 0,
                    reason='needs root (to drop CAP_SYS_NICE) with no rtprio limit')
def test_not_permitted_says_why_and_keeps_normal_scheduling():
    why, rows = child(10, ['setpriv', '--bounding-set=-sys_nice', '--inh-caps=-sys_nice'])
    assert 'not permitted' in why and 'rtprio' in why, why
    assert all(r[0] == os.SCHED_OTHER for r in rows), rows


def policies(pid):
    tids = [int(t) for t in os.listdir(f'/proc/{pid}/task')]
    return [(os.sched_getscheduler(t), os.sched_getparam(t).sched_priority) for t in tids]


@pytest.mark.skipif(not can_use_fifo(), reason='SCHED_FIFO not permitted for this user')
@pytest.mark.parametrize('mode', ['timer', 'on_state'])
def test_the_controller_is_real_time_in_timer_mode_only(ros_node, mode):
    from diagnostic_msgs.msg import DiagnosticArray
    from vdc_mm_control.ros_common import qos
    diags = ros_node.subscribe(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
    params = {'control_mode': mode, 'thread_priority': 12}
    with NodeProcess('vdc_controller', params=params) as proc:
        if mode == 'timer':
            assert proc.wait_for_output('SCHED_FIFO priority 12', 30), proc.output
            rows = policies(proc.proc.pid)
            assert len(rows) >= 3 and all(r == (os.SCHED_FIFO, 12) for r in rows), rows
            assert ros_node.spin_until(lambda: any(
                'scheduling' in st.name and st.message == 'SCHED_FIFO priority 12'
                for m in diags for st in m.status), 10.0)
        else:
            assert proc.wait_for_output('vdc controller for', 30), proc.output
            time.sleep(1.0)          # past the point where run_node would have applied it
            rows = policies(proc.proc.pid)
            assert len(rows) >= 3 and all(r[0] == os.SCHED_OTHER for r in rows), rows
            assert 'SCHED_FIFO' not in proc.output
        assert proc.stop() == 0, proc.output


@pytest.mark.skipif(shutil.which('setpriv') is None or os.geteuid() != 0
                    or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] > 0,
                    reason='needs root (to drop CAP_SYS_NICE) with no rtprio limit')
def test_a_controller_without_the_right_warns_and_runs_normally(ros_node):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from vdc_mm_control.ros_common import qos
    diags = ros_node.subscribe(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
    command = ['setpriv', '--bounding-set=-sys_nice', '--inh-caps=-sys_nice', sys.executable,
               '-u', '-m', 'vdc_mm_control.nodes.vdc_controller']
    with NodeProcess('vdc_controller', params={'control_mode': 'timer'},
                     command=command) as proc:
        assert proc.wait_for_output('normal scheduling', 30), proc.output
        assert 'thread_priority 50: not permitted' in proc.output
        assert all(r[0] == os.SCHED_OTHER for r in policies(proc.proc.pid))
        assert ros_node.spin_until(lambda: any(
            'scheduling' in st.name and st.level == DiagnosticStatus.WARN
            and 'not permitted' in st.message for m in diags for st in m.status), 10.0)
        assert proc.stop() == 0, proc.output
