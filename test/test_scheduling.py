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

from node_process import can_use_fifo, NodeProcess, policies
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


#: (node, parameters, the line that says it started, the priority its threads get (0: normal),
#: the scheduling status it reports (None: none, as it does not run in real time)).
NODES = {
    'controller, timer': ('vdc_controller', {'control_mode': 'timer'}, 'vdc controller for', 12,
                          'SCHED_FIFO priority 12'),
    'controller, on_state': ('vdc_controller', {'control_mode': 'on_state'},
                             'vdc controller for', 0, None),
    'controller, timer, priority 0': ('vdc_controller', {'control_mode': 'timer',
                                                         'thread_priority': 0},
                                      'vdc controller for', 0,
                                      'normal scheduling (thread_priority 0)'),
    'simulator, real time': ('pybullet_sim', {'lockstep': False}, 'pybullet_sim ready', 12,
                             'SCHED_FIFO priority 12'),
    'simulator, lockstep': ('pybullet_sim', {'lockstep': True}, 'pybullet_sim ready', 0, None),
}


@pytest.mark.skipif(not can_use_fifo(), reason='SCHED_FIFO not permitted for this user')
@pytest.mark.parametrize('case', list(NODES))
def test_a_node_is_real_time_exactly_when_it_runs_in_real_time(ros_node, case):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from vdc_mm_control.ros_common import qos
    module, params, ready, priority, message = NODES[case]
    diags = ros_node.subscribe(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
    with NodeProcess(module, params={'thread_priority': 12, **params}) as proc:
        assert proc.wait_for_output(ready, 60), proc.output
        time.sleep(1.0)          # past the point where run_node applies it
        rows = policies(proc.proc.pid)
        want = (os.SCHED_FIFO, priority) if priority else (os.SCHED_OTHER, 0)
        assert len(rows) >= 3 and all(r == want for r in rows), rows
        if message is None:
            assert 'SCHED_FIFO' not in proc.output and 'normal scheduling' not in proc.output
        else:
            assert ros_node.spin_until(lambda: any(
                'scheduling' in st.name and st.message == message
                and st.level == DiagnosticStatus.OK for m in diags for st in m.status), 10.0)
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
