"""The shared node helpers: parameter validation, command/state parsing, diagnostics."""

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vdc_mm_control.errors import MessageError, ParameterError
from vdc_mm_control.params.rcl_yaml import parse_ros_arguments
from vdc_mm_control.params.resolver import load_sources
from vdc_mm_control.ros_common.diagnostics import Diagnostics, RejectLog, WARN
from vdc_mm_control.ros_common.messages import (JointStateCache, make_command, parse_command,
                                                planar_pose, quaternion_to_yaw, sec_to_stamp,
                                                stamp_to_sec, yaw_to_quaternion)
from vdc_mm_control.ros_common.params import ParameterSet, ParamSpec, use_startup_sources

SPECS = (
    ParamSpec('rate', 100.0, 'loop rate [Hz]', min=1.0, max=2000.0),
    ParamSpec('joints', ['a', 'b'], 'joints', read_only=True, min_length=1),
    ParamSpec('mode', 'vdc', 'mode', choices=('vdc', 'pd')),
    ParamSpec('gains', [1.0, 2.0], 'one per joint', length='joints', min=0.0),
    ParamSpec('ids', [1, 2], 'servo ids', length='joints', min=0, max=252),
)


def make(ctx, args=()):
    node = Node('probe', context=ctx, cli_args=['--ros-args', *args])
    return node, ParameterSet(node, SPECS)


def test_defaults_and_int_for_float(ros_context):
    node, ps = make(ros_context, ['-p', 'rate:=500', '-p', 'gains:=[3, 4]'])
    assert ps['rate'] == 500.0 and isinstance(ps['rate'], float)
    assert ps['gains'] == [3.0, 4.0]
    assert ps['joints'] == ['a', 'b'] and ps['mode'] == 'vdc'
    node.destroy_node()


@pytest.mark.parametrize('arg, name', [
    ('rate:=0.5', 'rate'), ('rate:=abc', 'rate'), ('mode:=lqr', 'mode'),
    ('gains:=[1.0]', 'gains'), ('gains:=[1.0, -2.0]', 'gains'), ('ids:=[1, 300]', 'ids'),
    ('gains:=[1.0, .nan]', 'gains'), ('joints:=[]', 'joints'),
])
def test_bad_startup_value_names_the_parameter(ros_context, arg, name):
    with pytest.raises(ParameterError) as err:
        make(ros_context, ['-p', arg])
    assert err.value.name == name
    assert f"'{name}'" in str(err.value)


def test_live_change_validated(ros_context):
    changed = []
    node = Node('probe', context=ros_context)
    ps = ParameterSet(node, SPECS, on_change=changed.append)
    ok = node.set_parameters([Parameter('rate', value=250.0)])[0]
    assert ok.successful and ps['rate'] == 250.0 and changed == [['rate']]
    bad = node.set_parameters([Parameter('gains', value=[1.0, 2.0, 3.0])])[0]
    assert not bad.successful and 'gains' in bad.reason
    bad = node.set_parameters([Parameter('rate', value=-1.0)])[0]
    assert not bad.successful and ps['rate'] == 250.0
    ro = node.set_parameters([Parameter('joints', value=['x'])])[0]
    assert not ro.successful
    node.destroy_node()


def test_cross_check(ros_context):
    def cross(values):
        if values['mode'] == 'pd' and values['rate'] > 1000.0:
            return 'rate', 'pd mode supports at most 1000 Hz'
        return None
    node = Node('probe', context=ros_context, cli_args=['--ros-args', '-p', 'mode:=pd'])
    ps = ParameterSet(node, SPECS, cross_check=cross)
    res = node.set_parameters([Parameter('rate', value=1500.0)])[0]
    assert not res.successful and 'rate' in res.reason and ps['rate'] == 100.0
    node.destroy_node()


def test_parse_command():
    assert np.allclose(parse_command(make_command([1.0, 2.0]), 2), [1.0, 2.0])
    with pytest.raises(MessageError):
        parse_command(make_command([1.0]), 2)
    msg = Float64MultiArray()
    msg.data = [1.0, float('nan')]
    with pytest.raises(MessageError):
        parse_command(msg, 2)


def js(names, pos, vel, eff=None, t=1.5):
    m = JointState()
    m.header.stamp = sec_to_stamp(t)
    m.name, m.position, m.velocity = names, pos, vel
    m.effort = eff if eff is not None else [0.0] * len(names)
    return m


def test_joint_state_cache_merges_by_name():
    c = JointStateCache(['a', 'b', 'c'])
    assert c.update(js(['c', 'x', 'a'], [3.0, 9.0, 1.0], [30.0, 9.0, 10.0])) == 2
    assert not c.complete() and c.missing() == ['b']
    c.update(js(['b'], [2.0], [20.0], t=2.0))
    assert c.complete()
    assert np.allclose(c.position, [1, 2, 3]) and np.allclose(c.velocity, [10, 20, 30])
    assert c.oldest_stamp() == pytest.approx(1.5)
    with pytest.raises(MessageError):
        c.update(js(['a', 'b'], [1.0], [1.0, 2.0]))
    with pytest.raises(MessageError):
        c.update(js(['a'], [float('inf')], [0.0]))
    assert np.allclose(c.position, [1, 2, 3])


def test_joint_state_cache_tells_a_restarted_source_only_for_a_valid_message():
    c = JointStateCache(['a', 'b'])
    restarts = []
    c.update(js(['a'], [1.0], [0.0], t=5.0), on_went_back=restarts.append)
    c.update(js(['b'], [2.0], [0.0], t=3.0), on_went_back=restarts.append)   # another source
    assert restarts == []
    with pytest.raises(MessageError):
        c.update(js(['a'], [float('nan')], [0.0], t=1.0), on_went_back=restarts.append)
    assert restarts == [] and c.oldest_stamp() == pytest.approx(3.0)
    c.update(js(['a', 'x'], [4.0, 0.0], [0.0, 0.0], t=1.0), on_went_back=restarts.append)
    assert restarts == [pytest.approx(5.0)] and c.position[0] == 4.0


def _odometry(x=1.0, y=-2.0, q=(0.0, 0.0, 0.0, 1.0), t=3.25):
    msg = Odometry()
    msg.header.stamp = sec_to_stamp(t)
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = q
    return msg


def test_planar_pose_refuses_what_has_no_yaw():
    t, (x, y, yaw) = planar_pose(_odometry(q=yaw_to_quaternion(0.7)))
    assert (t, x, y) == (3.25, 1.0, -2.0) and yaw == pytest.approx(0.7)
    with pytest.raises(MessageError, match='unit quaternion'):
        planar_pose(_odometry(q=(0.0, 0.0, 0.0, 0.0)))        # an unset orientation
    with pytest.raises(MessageError, match='unit quaternion'):
        planar_pose(_odometry(q=(0.0, 0.0, 0.5, 0.5)))
    with pytest.raises(MessageError, match='non-finite'):
        planar_pose(_odometry(y=float('nan')))


def test_time_and_yaw_helpers():
    assert stamp_to_sec(sec_to_stamp(12.345678901)) == pytest.approx(12.345678901, abs=1e-9)
    for yaw in (-3.0, -0.5, 0.0, 1.0, 3.1):
        assert quaternion_to_yaw(*yaw_to_quaternion(yaw)) == pytest.approx(yaw)


def test_diagnostics_and_reject_log(ros_node):
    target = Node('diag_source', context=ros_node.context)
    ros_node.executor.add_node(target)
    log = RejectLog(target, '/cmd')
    diag = Diagnostics(target, hardware_id='unit-test', period=0.2)
    diag.add_task('input', lambda: (log.level(), 'inputs', log.values()))
    got = ros_node.subscribe(DiagnosticArray, '/diagnostics')
    log.reject('wrong length')
    log.reject('wrong length')
    assert ros_node.spin_until(lambda: len(got) > 0, timeout=10.0)
    st = got[-1].status[0]
    assert st.name == 'diag_source: input' and st.level == WARN and st.hardware_id == 'unit-test'
    assert {kv.key: kv.value for kv in st.values}['/cmd rejected'] == '2'
    ros_node.executor.remove_node(target)
    target.destroy_node()


def test_empty_list_default(ros_context):
    specs = (ParamSpec('names', [], 'optional names', type=Parameter.Type.STRING_ARRAY),
             ParamSpec('gains', [], 'optional gains', type=Parameter.Type.DOUBLE_ARRAY))
    node = Node('probe', context=ros_context)
    ps = ParameterSet(node, specs)
    assert ps['names'] == [] and ps['gains'] == []
    # readable through the parameter API (ros2 param get/dump): not left "uninitialized"
    assert [node.get_parameter(n).value for n in ('names', 'gains')] == [[], []]
    node.set_parameters([Parameter('names', Parameter.Type.STRING_ARRAY, ['b'])])
    assert ps['names'] == ['b']
    refused = node.set_parameters([Parameter('names', Parameter.Type.INTEGER_ARRAY, [1])])
    assert not refused[0].successful and ps['names'] == ['b']
    node.destroy_node()
    node = Node('probe2', context=ros_context,
                cli_args=['--ros-args', '-p', 'names:=[a]', '-p', 'gains:=[1.0, 2.5]'])
    ps = ParameterSet(node, specs)
    assert ps['names'] == ['a'] and ps['gains'] == [1.0, 2.5]
    node.destroy_node()


def test_empty_list_in_a_params_file(ros_context, tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('probe:\n  ros__parameters:\n    gains: []\n    names: []\n')
    specs = (ParamSpec('names', ['x'], 'names', type=Parameter.Type.STRING_ARRAY),
             ParamSpec('gains', [], 'optional gains', type=Parameter.Type.DOUBLE_ARRAY))
    node = Node('probe', context=ros_context, cli_args=['--ros-args', '--params-file', str(f)])
    ps = ParameterSet(node, specs)
    assert ps['gains'] == []
    node.destroy_node()


def test_spec_types_are_generate_parameter_library_names(ros_context):
    specs = (ParamSpec('names', [], 'names', type='string_array', choices=('a', 'b')),
             ParamSpec('n', 3, 'count', type='int', min=1, max=9),
             ParamSpec('legacy', [], 'an rclpy type still works',
                       type=Parameter.Type.DOUBLE_ARRAY))
    assert [s.ptype for s in specs] == ['string_array', 'int', 'double_array']
    node = Node('probe', context=ros_context)
    ps = ParameterSet(node, specs)
    assert ps['names'] == [] and ps['n'] == 3 and ps['legacy'] == []
    desc = node.describe_parameter('n')
    assert desc.additional_constraints == 'in [1, 9]' and desc.description == 'count'
    assert 'each one of a, b' in node.describe_parameter('names').additional_constraints
    node.destroy_node()


def test_startup_sources_decide_not_rcl_s_merge(ros_context, tmp_path):
    """run_node's sources: the resolved values are declared, rcl's overrides ignored."""
    a = tmp_path / 'a.yaml'
    a.write_text('probe:\n  ros__parameters:\n    rate: 50\n    gains: [1.0, 2.0]\n')
    b = tmp_path / 'b.yaml'
    b.write_text('probe:\n  ros__parameters:\n    rate: 62.5\n    gains: []\n'
                 '    joints: [x]\n')
    args = ['--ros-args', '--params-file', str(a), '--params-file', str(b)]
    plain = Node('probe', context=ros_context, cli_args=args)
    rcl = ParameterSet(plain, SPECS[:2] + (ParamSpec('gains', [1.0], 'g', min=0.0),))
    assert rcl['rate'] == 50.0 and rcl['gains'] == [1.0, 2.0]   # rcl kept the earlier values
    plain.destroy_node()
    use_startup_sources(load_sources(parse_ros_arguments(args).sources))
    try:
        node = Node('probe', context=ros_context, cli_args=args)
        ps = ParameterSet(node, SPECS[:2] + (ParamSpec('gains', [1.0], 'g', min=0.0),))
        assert ps['rate'] == 62.5 and ps['gains'] == [] and ps['joints'] == ['x']
        assert node.get_parameter('rate').value == 62.5
        assert node.get_parameter('joints').value == ['x']
        ok = node.set_parameters([Parameter('rate', value=70.0)])[0]
        assert ok.successful and ps['rate'] == 70.0       # live changes work as before
        node.destroy_node()
        bad = tmp_path / 'c.yaml'
        bad.write_text('probe:\n  ros__parameters:\n    rate: fast\n')
        use_startup_sources(load_sources([str(bad)]))
        node = Node('probe', context=ros_context)
        with pytest.raises(ParameterError, match="'rate'.*c.yaml, line 3"):
            ParameterSet(node, SPECS)
        node.destroy_node()
    finally:
        use_startup_sources(None)
