"""
Real-time scheduling of a node's process: SCHED_FIFO for every thread (Linux; no ROS imports).

A control loop that shares its CPUs with other work is late when that work runs: on the 2-core
VM, with two busy loops beside the real-time simulation, the controller's steps came up to 70 ms
apart and the arm lost its delay margin (docs/results.md, "Real time"). Under SCHED_FIFO the
node's threads preempt every normally scheduled task. What ros2_control's controller manager
does for its update thread (``thread_priority``, 50), here for all of the node's threads: the
executor's, the DDS middleware's (whose delivery is part of the loop) and a driver's bus thread.
Threads started later inherit the policy from the thread that starts them.

Permitted for root, for a process with CAP_SYS_NICE, or up to the user's ``rtprio`` limit
(``/etc/security/limits.conf``, e.g. ``@realtime - rtprio 98``); otherwise refused, and the node
runs with normal scheduling (said in its log).
"""

import os
from typing import Optional

#: Highest SCHED_FIFO priority Linux allows.
MAX_PRIORITY = 99


def apply_thread_priority(priority: int) -> Optional[str]:
    """
    Put every thread of this process under SCHED_FIFO at ``priority`` (1-99; 0: leave them).

    Return None on success (or for 0), else why it was not done (the threads that could be
    changed keep SCHED_FIFO; a refusal usually comes at the first one).
    """
    priority = int(priority)
    if priority <= 0:
        return None
    if not 1 <= priority <= MAX_PRIORITY:
        return f'priority {priority} is outside 1-{MAX_PRIORITY}'
    if not hasattr(os, 'sched_setscheduler'):
        return 'SCHED_FIFO is not available on this system'
    param = os.sched_param(priority)
    try:
        threads = [int(t) for t in os.listdir('/proc/self/task')]
    except OSError as exc:
        return f'cannot list the threads ({exc})'
    for tid in threads:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:
            continue                    # the thread ended meanwhile
        except PermissionError:
            return ('not permitted (needs CAP_SYS_NICE, which root has, or an rtprio limit of '
                    f'at least {priority}, e.g. "@realtime - rtprio 98" in '
                    '/etc/security/limits.conf)')
        except OSError as exc:
            return str(exc)
    return None
