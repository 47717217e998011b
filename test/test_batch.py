"""
The in-process batch runner against the DDS stack on the seed scenario: the same run, bit for bit.

The main job (``vdc_run_scenario``: three node processes over DDS, the recorder) and the batch
runner (``vdc_batch``: the same classes in one process) run the seed scenario with the package
configuration. Every message of the contract's topics that both record must be equal field by
field, floats bit for bit (the serialised bytes may differ in CDR padding, which holds whatever
the serialiser's buffer held), and so must the metrics, but for the wall-clock ``timing``.
"""

import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from vdc_mm_control.errors import ParameterError
from vdc_mm_control.tools.batch import BatchError, main as batch_main, run_batch

REPO = pathlib.Path(__file__).resolve().parent.parent
#: The topics both runs must agree on, message for message.
COMPARED = ('/joint_states', '/odom', '/localization/odom', '/ground_truth/odom',
            '/ground_truth/end_effector', '/clock', '/wheel_base_controller/commands',
            '/arm_controller/commands', '/vdc_controller/joint_trajectory',
            '/trajectory_node/desired_path', '/vdc_controller/commanded_efforts',
            '/vdc_controller/tracking_error', '/vdc_controller/parameter_estimates',
            '/vdc_controller/end_effector/actual', '/vdc_controller/end_effector/desired')


def _canonical(msg):
    """Return a message as nested tuples: arrays as (dtype, bytes), so floats compare bitwise."""
    out = []
    for name in sorted(vars(msg)):
        if name == '__msgtype__':
            continue
        v = getattr(msg, name)
        if isinstance(v, np.ndarray):
            out.append((name, v.dtype.str, v.tobytes()))
        elif hasattr(v, '__msgtype__'):
            out.append((name, _canonical(v)))
        elif isinstance(v, list):
            out.append((name, tuple(_canonical(x) if hasattr(x, '__msgtype__') else x
                                    for x in v)))
        else:
            out.append((name, v))
    return tuple(out)


def _messages(bag: pathlib.Path) -> dict:
    """Return topic -> the distinct messages in order (the DDS stack republishes t = 0)."""
    out = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic in COMPARED:
                out.setdefault(conn.topic, []).append(
                    _canonical(reader.deserialize(raw, conn.msgtype)))
    for topic, msgs in out.items():
        seen = set()
        out[topic] = [m for m in msgs if not (m in seen or seen.add(m))]
    return out


def _main_job(results: pathlib.Path, name: str, *extra: str) -> dict:
    proc = subprocess.run([sys.executable, '-m', 'vdc_mm_control.tools.run_scenario',
                           '--results', str(results), '--name', name, *extra],
                          capture_output=True, text=True, timeout=900, cwd=str(REPO))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with open(results / name / 'metrics.json') as f:
        return json.load(f)


@pytest.fixture(scope='module')
def both(tmp_path_factory):
    results = tmp_path_factory.mktemp('runs')
    dds = _main_job(results, 'dds')
    batch = run_batch(str(results / 'batch'))
    return results, dds, batch


def test_batch_messages_are_the_dds_stacks_bit_for_bit(both):
    results, _, _ = both
    dds = _messages(results / 'dds' / 'bag')
    batch = _messages(results / 'batch' / 'bag')
    assert set(dds) == set(batch) == set(COMPARED)
    for topic in COMPARED:
        a, b = dds[topic], batch[topic]
        # the runs stop on the same simulated time; the DDS stack records on while its nodes
        # stop (by the wall clock: a few states more, or a few hundred on a loaded machine)
        # and the controller's shutdown zero command, the batch the last state's answer:
        # compare what both hold
        n = min(len(a), len(b))
        if topic.endswith('/commands'):
            n -= 1
        assert n > 2000 or topic in ('/vdc_controller/joint_trajectory',
                                     '/trajectory_node/desired_path',
                                     '/localization/odom'), (topic, n)
        assert len(b) - len(a) <= 2, (topic, len(a), len(b))     # the DDS run lost none
        first = next((i for i in range(n) if a[i] != b[i]), None)
        assert first is None, f'{topic}: message {first} differs'


def test_batch_metrics_are_the_dds_stacks(both):
    _, dds, batch = both
    dds, batch = dict(dds), dict(batch)
    dds.pop('timing'), batch.pop('timing')
    batch.pop('figures')
    assert batch == dds
    assert batch['ee_rms_error_m'] < 3e-3


def test_batch_run_folder_is_the_main_jobs(both):
    results, _, _ = both
    run = results / 'batch'
    for fig in ('fig4_path_3d.png', 'fig5_tracking_xyz.png', 'fig6_efforts.png'):
        assert (run / fig).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', fig
    counts = {}
    with AnyReader([run / 'bag'], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _, raw in reader.messages():       # standard CDR, every topic
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    assert set(counts) >= set(COMPARED), set(COMPARED) - set(counts)


def test_single_process_stack_is_the_same_run(both, tmp_path):
    """The nodes on one executor in one process (--single-process): the same messages."""
    results, dds, _ = both
    one = _main_job(tmp_path, 'one', '--single-process')
    assert one['timing']['single_process'] is True
    a, b = dict(dds), dict(one)
    a.pop('timing'), b.pop('timing')
    assert a == b
    ref = _messages(results / 'dds' / 'bag')
    got = _messages(tmp_path / 'one' / 'bag')
    assert set(got) == set(ref), set(ref) ^ set(got)
    for topic in COMPARED:
        n = min(len(ref[topic]), len(got[topic])) - (1 if topic.endswith('/commands') else 0)
        assert n > 2000 or topic in ('/vdc_controller/joint_trajectory',
                                     '/trajectory_node/desired_path',
                                     '/localization/odom'), (topic, n)
        assert ref[topic][:n] == got[topic][:n], topic


def test_batch_refuses_what_it_cannot_run(tmp_path):
    with pytest.raises(BatchError, match='lockstep'):
        run_batch(str(tmp_path / 'a'), ['pybullet_sim.lockstep=false'], bag=False)
    with pytest.raises(ParameterError, match='payload_mass'):
        run_batch(str(tmp_path / 'b'), ['pybullet_sim.payload_mass=-1.0'], bag=False)


@pytest.mark.parametrize('option,text,expected', [
    ('--scenario', 'vdc_controller:\n  ros__parameters:\n    bandwidth: [1, 2\n',
     'not valid YAML: line 4, column 1'),
    ('--stack', 'nodes: [\n', 'not valid YAML: line 2, column 1'),
    ('--stack', '[1, 2]\n', 'a stack file is a mapping'),
    ('--params-file', 'vdc_controller:\n  ros__parameters:\n    bandwidth: {\n',
     'not valid YAML'),
])
def test_tools_refuse_unreadable_files_in_one_line(tmp_path, option, text, expected):
    """A broken stack, scenario or parameter file: one line naming the file, no traceback."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text(text)
    with pytest.raises(SystemExit) as exc:
        batch_main([option, str(bad), '--results', str(tmp_path), '--no-figures'])
    message = str(exc.value.code)
    assert message.startswith('vdc_batch: ') and expected in message and str(bad) in message
    assert '\n' not in message
    assert [p.name for p in tmp_path.iterdir()] == ['bad.yaml']      # no run folder made


def test_tools_refuse_a_stack_that_cannot_be_read(tmp_path):
    """A stack file that is not text (a binary copied by mistake): one line, no run folder."""
    stack = tmp_path / 'stack.yaml'
    stack.write_bytes(b'nodes: [\xff\xfe]\n')
    with pytest.raises(SystemExit) as exc:
        batch_main(['--stack', str(stack), '--results', str(tmp_path), '--no-figures'])
    message = str(exc.value.code)
    assert message.startswith('vdc_batch: cannot read') and str(stack) in message
    assert 'not UTF-8' in message and '\n' not in message
    assert [p.name for p in tmp_path.iterdir()] == ['stack.yaml']
