"""
The parameter spec files, the resolver and the generated files.

Oracles: rclpy itself for how rcl types and merges parameter files (in-process, a Context of
its own per case), the library's own settings classes and constants for the defaults that
restate them, and the generator for the checked-in files.
"""

import math

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node

from vdc_mm_control.errors import ParameterError, StartupError
from vdc_mm_control.params import (COMMON, node_names, read_parameter_file, resolve,
                                   resolve_arguments, resolve_detailed, specs)
from vdc_mm_control.params.loader import parse_entry, SpecError
from vdc_mm_control.params.rcl_yaml import (format_value, read_parameter_text, scalar_value,
                                            section_matches)
from vdc_mm_control.tools import params as tool
from vdc_mm_control.tools.stack_description import overrides_yaml, parse_overrides
import yaml

NODES = ('dynamixel_arm_driver', 'pybullet_sim', 'trajectory_node', 'vdc_controller',
         'wheel_base_driver')


def rcl_view(argv, node_name='probe', namespace=None):
    """Return the parameter overrides rclpy gives a node for ``--ros-args argv`` (the oracle)."""
    ctx = Context()
    rclpy.init(args=['probe', '--ros-args', *argv], context=ctx)
    try:
        node = Node(node_name, context=ctx, namespace=namespace)
        # rclpy's merged overrides for this node (declaring them all would fail on NOT_SET)
        out = {n: p.value for n, p in node._parameter_overrides.items()}
        node.destroy_node()
        return out
    finally:
        rclpy.try_shutdown(context=ctx)


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def same(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


# ---------------------------------------------------------------------- generated files
def test_generated_files_are_up_to_date():
    stale = tool.stale_files()
    assert not stale, f'stale generated files {stale}: run `{tool.COMMAND}`'


def test_every_node_has_a_spec_file_and_a_shipped_config():
    assert tuple(node_names()) == NODES
    for node in NODES:
        shipped = read_parameter_file(str(tool.REPO / 'config' / f'{node}.yaml'))
        assert [s.pattern for s in shipped] == [f'/{node}']
        values = {k: v for k, v, _ in shipped[0].params}
        assert values == {s.name: s.default for s in specs(node)}
        assert yaml.safe_load(tool.config_text(node))[node]['ros__parameters'] == values


@pytest.mark.parametrize('value', [0.015, 1e-06, 1.0e20, -2.5e-12, 66.6667, 0.0, 3, -7, True,
                                   '', 'on_state', 'MX-64', '/dev/ttyUSB0', 'y', 'on', '1.0',
                                   '010', "it's", 'a b', '1e-4', [], [0.03], [1, -1],
                                   ['MX-64', 'y'], [True, False]])
def test_written_values_read_back_the_same_by_rcl_and_pyyaml(value):
    text = format_value(value)
    (section,) = read_parameter_text(f'n:\n  ros__parameters:\n    p: {text}\n', 'test')
    assert same(section.params[0][1], value) or (
        isinstance(value, list) and section.params[0][1] == value), text
    assert yaml.safe_load(f'p: {text}')['p'] == value, text


# ---------------------------------------------------------------------- rcl's typing and merge
SCALARS = ['1e-4', '010', '0x1F', '-0x10', '08', 'y', 'N', 'on', 'Off', 'TRUE', '~', 'null',
           '1e999', '-1e999', '.nan', '.inf', '-.Inf', 'nan', 'inf', '-infinity', '1_000',
           '0x1.8p1', '.5', '5.', '+3', '-0', '1e-320', '1e-300', '99999999999999999999',
           "'1.0'", '"true"', 'abc', 'MX-64', '/dev/ttyUSB0', '1.0e+20', '12:30', '0o17',
           '[1, 2]', '[1.0, 2.5]', '[a, b]', '[true, no]', "['1', b]", '[]', '"multi word"']


def test_scalar_typing_is_rcl_s(tmp_path):
    body = ''.join(f'    p{i}: {text}\n' for i, text in enumerate(SCALARS))
    path = write(tmp_path, 'scalars.yaml', 'probe:\n  ros__parameters:\n' + body)
    oracle = rcl_view(['--params-file', path])
    ours = {k: v for k, v, _ in read_parameter_file(path)[0].params}
    for i, text in enumerate(SCALARS):
        want, got = oracle.get(f'p{i}'), ours[f'p{i}']
        if want is None:                      # rclpy: an empty list is NOT_SET
            assert got == [], text
        elif isinstance(want, list):
            assert [type(v) for v in got] == [type(v) for v in want] and got == want, text
        else:
            assert same(got, want), (text, got, want)


@pytest.mark.parametrize('text, words', [
    ('probe:\n  ros__parameters:\n    p: [1.0, 2]\n', 'one type'),
    ('probe:\n  ros__parameters:\n    p:\n', 'no value'),
])
def test_files_rcl_refuses_are_refused_naming_the_parameter(tmp_path, text, words):
    path = write(tmp_path, 'bad.yaml', text)
    with pytest.raises(Exception) as refused:        # the oracle: rcl refuses the file
        rcl_view(['--params-file', path])
    assert type(refused.value).__name__ == 'RCLError'
    with pytest.raises(ParameterError) as err:
        read_parameter_file(path)
    assert err.value.name == 'p' and words in str(err.value) and path in str(err.value)


def test_a_nested_list_is_refused_which_rcl_garbles(tmp_path):
    path = write(tmp_path, 'nested.yaml', 'probe:\n  ros__parameters:\n    p: [[1.0], 2.0]\n')
    assert rcl_view(['--params-file', path]) == {'p': [1.0], '2.0': None}    # rcl: garbled
    with pytest.raises(ParameterError, match="'p'.*plain values"):
        read_parameter_file(path)


@pytest.mark.parametrize('text', ['pro*:\n  ros__parameters:\n    p: 1\n',
                                  'probe:\n  p: 1\n', '- a\n- b\n'])
def test_malformed_files_are_refused(tmp_path, text):
    path = write(tmp_path, 'bad.yaml', text)
    with pytest.raises(StartupError, match='bad.yaml'):
        read_parameter_file(path)


@pytest.mark.parametrize('pattern, fqn, match', [
    ('vdc_controller', '/vdc_controller', True), ('/vdc_controller', '/vdc_controller', True),
    ('/**', '/a/b/vdc_controller', True), ('/*', '/vdc_controller', True),
    ('/*', '/robot/vdc_controller', False), ('/*/vdc_controller', '/robot/vdc_controller', True),
    ('/*/vdc_controller', '/vdc_controller', False),
    ('/**/vdc_controller', '/vdc_controller', True),
    ('/**/vdc_controller', '/a/b/vdc_controller', True),
    ('vdc_controller', '/robot/vdc_controller', False),
    ('robot/vdc_controller', '/robot/vdc_controller', True),
])
def test_section_matching(pattern, fqn, match):
    assert section_matches(pattern, fqn) is match


MERGE_CASES = {
    # name: (files as paths or {name: text}, argv before the files, argv after, namespace)
    'node file then scenario': (['config/vdc_controller.yaml', 'config/paper_scenario.yaml'],
                                [], [], '/'),
    'wildcard after the node section': ({
        'a': 'vdc_controller:\n  ros__parameters:\n    control_rate: 80.0\n',
        'b': '/**:\n  ros__parameters:\n    control_rate: 90.0\n'}, [], [], '/'),
    'node section after the wildcard': ({
        'a': '/**:\n  ros__parameters:\n    control_rate: 90.0\n',
        'b': '/vdc_controller:\n  ros__parameters:\n    control_rate: 80.0\n'}, [], [], '/'),
    'one file, wildcard first': ({
        'a': '/**:\n  ros__parameters:\n    gain_set: seed\nvdc_controller:\n'
             '  ros__parameters:\n    gain_set: default\n    max_payload: 0.25\n'}, [], [], '/'),
    '-p after a file': (['config/vdc_controller.yaml'], [], ['-p', 'control_rate:=100.0'], '/'),
    'file after -p': ({'a': 'vdc_controller:\n  ros__parameters:\n    control_rate: 70.0\n'},
                      ['-p', 'control_rate:=100.0', '-p', 'vdc_controller:gain_set:=seed'], [],
                      '/'),
    'namespaced': ({'a': 'robot:\n  vdc_controller:\n    ros__parameters:\n'
                         '      control_rate: 70.0\n/**/vdc_controller:\n  ros__parameters:\n'
                         '    arm_joints: [a, b]\nvdc_controller:\n  ros__parameters:\n'
                         '    control_rate: 10.0\n'}, [], [], '/robot'),
}


@pytest.mark.parametrize('case', list(MERGE_CASES))
def test_merge_agrees_with_rcl_where_rcl_keeps_every_value(case, tmp_path):
    files, before, after, ns = MERGE_CASES[case]
    if isinstance(files, dict):
        files = [write(tmp_path, f'{k}.yaml', v) for k, v in files.items()]
    argv = before + [a for f in files for a in ('--params-file', f)] + after
    oracle = rcl_view(argv, 'vdc_controller', ns)
    ours = resolve_arguments('vdc_controller', ['--ros-args'] + argv, namespace=ns).values
    assert oracle, 'the oracle saw no parameters'
    specs_by_name = {s.name: s for s in specs('vdc_controller')}
    for name, value in oracle.items():
        if value is None:                     # rclpy: an empty list is NOT_SET
            value = []
        spec = specs_by_name.get(name)
        if spec is not None and spec.ptype == 'double':
            value = float(value)
        if spec is not None and spec.ptype == 'double_array':
            value = [float(v) for v in value]
        if name in ours:
            assert ours[name] == value, (name, ours[name], value)


def test_a_later_value_of_another_type_wins_where_rcl_keeps_the_earlier(tmp_path):
    """The merge of rcl keeps the earlier value; the resolver the later (the node uses it)."""
    a = write(tmp_path, 'a.yaml', 'vdc_controller:\n  ros__parameters:\n    control_rate: 50\n'
              '    adaptation_rate: [0.03]\n')
    b = write(tmp_path, 'b.yaml', 'vdc_controller:\n  ros__parameters:\n    control_rate: 62.5'
              '\n    adaptation_rate: []\n')
    oracle = rcl_view(['--params-file', a, '--params-file', b], 'vdc_controller')
    assert oracle['control_rate'] == 50 and oracle['adaptation_rate'] == [0.03]
    ours = resolve('vdc_controller', [a, b])
    assert ours['control_rate'] == 62.5 and ours['adaptation_rate'] == []


def test_rcl_applies_sections_in_first_appearance_order_the_resolver_in_file_order(tmp_path):
    a = write(tmp_path, 'a.yaml', 'vdc_controller:\n  ros__parameters:\n    max_payload: 0.1\n')
    b = write(tmp_path, 'b.yaml', '/**:\n  ros__parameters:\n    max_payload: 0.2\n')
    c = write(tmp_path, 'c.yaml', 'vdc_controller:\n  ros__parameters:\n    max_payload: 0.3\n')
    argv = ['--params-file', a, '--params-file', b, '--params-file', c]
    assert rcl_view(argv, 'vdc_controller')['max_payload'] == 0.2
    assert resolve('vdc_controller', [a, b, c])['max_payload'] == 0.3


# ---------------------------------------------------------------------- the resolver
def test_defaults_are_the_seed_hardware_and_the_scenario_sets_the_simulation():
    p = resolve('vdc_controller')
    assert (p['control_mode'], p['adaptation_rate'], p['max_payload']) == ('timer', [0.1], 1.0)
    assert p['executor'] == 'single' and p['use_sim_time'] is False
    sim = resolve('vdc_controller', ['config/vdc_controller.yaml', 'config/paper_scenario.yaml'])
    assert sim['control_mode'] == 'on_state' and sim['executor'] == 'events'
    assert sim['use_sim_time'] is True
    assert resolve('dynamixel_arm_driver')['models'] == []     # = MX-64 on every joint


@pytest.mark.parametrize('text, name, words', [
    ('vdc_controller:\n  ros__parameters:\n    max_payload: abc\n', 'max_payload', 'a number'),
    ('vdc_controller:\n  ros__parameters:\n    max_payload: 500.0\n', 'max_payload', '<= 100'),
    ('vdc_controller:\n  ros__parameters:\n    world_gains: [1.0, 2.0]\n', 'world_gains',
     '3 elements'),
    ('vdc_controller:\n  ros__parameters:\n    control_mode: lockstep\n', 'control_mode',
     'one of'),
    ('vdc_controller:\n  ros__parameters:\n    max_paylod: 0.5\n', 'max_paylod',
     "did you mean 'max_payload'"),
    ('/**:\n  ros__parameters:\n    control_rate: fast\n', 'control_rate', 'a number'),
    ('/**:\n  ros__parameters:\n    executor: multi\n', 'executor', 'one of'),
    ('/**:\n  ros__parameters:\n    use_sim_time: 1\n', 'use_sim_time', 'a bool'),
    ('/**/vdc_controller:\n  ros__parameters:\n    lambda: [1.0, -1.0]\n', 'lambda', '>='),
])
def test_a_wrong_value_in_the_second_file_names_the_parameter_and_the_file(tmp_path, text, name,
                                                                           words):
    path = write(tmp_path, 'second.yaml', text)
    with pytest.raises(ParameterError) as err:
        resolve('vdc_controller', ['config/vdc_controller.yaml', path])
    assert err.value.name == name and words in str(err.value)
    assert f'{path}, line 3' in str(err.value) and err.value.source == f'{path}, line 3'


def test_what_the_node_ignores_is_ignored(tmp_path):
    path = write(tmp_path, 'shared.yaml', '/**:\n  ros__parameters:\n    port: /dev/ttyX\n'
                 '    qos_overrides:\n      /odom:\n        publisher:\n          depth: 5\n'
                 'pybullet_sim:\n  ros__parameters:\n    gui: not_a_bool\n')
    p = resolve('vdc_controller', [path])
    assert 'port' not in p and p['control_rate'] == 66.6667


def test_overrides_come_last_and_are_checked():
    p = resolve('wheel_base_driver', ['config/wheel_base_driver.yaml'],
                overrides={'wheel_radius': 0.06, 'baudrate': 57600})
    assert p['wheel_radius'] == 0.06 and p['baudrate'] == 57600
    with pytest.raises(ParameterError, match="'wheel_radius'.*overrides"):
        resolve('wheel_base_driver', overrides={'wheel_radius': 'big'})
    with pytest.raises(ParameterError, match="'wheel_radius'"):
        resolve('wheel_base_driver', overrides={'wheel_radius': -1.0})
    with pytest.raises(ParameterError, match="'no_such'"):
        resolve('wheel_base_driver', overrides={'no_such': 1})


def test_lengths_are_checked_after_the_merge(tmp_path):
    two = write(tmp_path, 'two.yaml', 'dynamixel_arm_driver:\n  ros__parameters:\n'
                '    joints: [a, b]\n    ids: [4, 5]\n    zero_offsets: [0.0, 0.1]\n'
                '    directions: [1, -1]\n    effort_limits: [2.0, 2.0]\n')
    p = resolve('dynamixel_arm_driver', ['config/dynamixel_arm_driver.yaml', two])
    assert p['ids'] == [4, 5] and p['directions'] == [1, -1]
    with pytest.raises(ParameterError, match="'ids'.*one element per entry of 'joints'") as err:
        resolve('dynamixel_arm_driver', [two], overrides={'ids': [4, 5, 6]})
    assert err.value.source == 'overrides'
    for bad, words in (({'ids': [4, 4]}, 'unique'), ({'directions': [1, 0]}, 'one of'),
                       ({'baudrate': 1234}, 'one of'), ({'protocol_version': 3.0}, 'one of')):
        with pytest.raises(ParameterError, match=words):
            resolve('dynamixel_arm_driver', [two], overrides=bad)


def test_vdc_stack_set_overrides_file_is_checked(tmp_path):
    path = write(tmp_path, 'overrides.yaml', overrides_yaml(parse_overrides(
        ['vdc_controller.control_rate=fast', 'pybullet_sim.payload_mass=0.5'])))
    with pytest.raises(ParameterError, match=r"'control_rate'.*a number.*overrides\.yaml"):
        resolve('vdc_controller', ['config/vdc_controller.yaml', path])
    assert resolve('pybullet_sim', ['config/pybullet_sim.yaml', path])['payload_mass'] == 0.5


def test_origins_say_where_each_value_came_from():
    res = resolve_detailed('pybullet_sim', ['config/pybullet_sim.yaml',
                                            'config/paper_scenario.yaml'])
    assert res.origins['initial_joint_positions'].startswith('config/paper_scenario.yaml, line')
    assert res.origins['physics_rate'].startswith('config/paper_scenario.yaml')
    assert res.origins['gui'].startswith('config/paper_scenario.yaml')
    assert res.origins['wheel_contact'].startswith('config/pybullet_sim.yaml')
    assert resolve_detailed('pybullet_sim').origins['wheel_contact'] == 'default'


def test_command_line_rules():
    res = resolve_arguments('vdc_controller', [
        'prog', 'user-arg', '--ros-args', '-p', 'control_rate:=50', '--log-level', 'warn',
        '-r', '__node:=ctrl', '--', '-p', 'ignored:=1', '--ros-args',
        '-p', 'ctrl:gain_set:=seed', '-p', 'vdc_controller:max_payload:=0.5'])
    assert res.values['control_rate'] == 50.0 and res.values['gain_set'] == 'seed'
    assert res.values['max_payload'] == 1.0      # addressed to the old name: not this node
    with pytest.raises(ParameterError, match="'lambda'.*one type"):
        resolve_arguments('vdc_controller', ['--ros-args', '-p', 'lambda:=[1, 2.0]'])
    with pytest.raises(StartupError, match='name:=value'):
        resolve_arguments('vdc_controller', ['--ros-args', '-p', 'control_rate:='])


# ---------------------------------------------------------------------- the spec files
def test_spec_files_restate_the_library_exactly():
    """Allowed values and defaults that the library defines must be the library's."""
    from vdc_mm_control.core.controllers import CONTROLLER_TYPES, GAIN_SETS
    from vdc_mm_control.dynamixel import bus_loop as bl, control_table as ct
    from vdc_mm_control.dynamixel.bus import SUPPORTED_BAUDRATES
    from vdc_mm_control.planning.mobile_ik import IkSettings, START_MODES
    from vdc_mm_control.planning.paths import PATH_SHAPES
    from vdc_mm_control.planning.planner import PlannerSettings
    from vdc_mm_control.sim import loop_timing as lt, sensors

    def spec(node, name):
        return {s.name: s for s in specs(node)}[name]
    for node, name, choices in (
            ('vdc_controller', 'controller_type', CONTROLLER_TYPES),
            ('vdc_controller', 'gain_set', GAIN_SETS),
            ('trajectory_node', 'path_shape', PATH_SHAPES),
            ('trajectory_node', 'start_mode', START_MODES),
            ('dynamixel_arm_driver', 'models', ct.MODEL_NAMES),
            ('dynamixel_arm_driver', 'baudrate', SUPPORTED_BAUDRATES),
            ('dynamixel_arm_driver', 'on_command_timeout', bl.ON_COMMAND_TIMEOUT),
            ('dynamixel_arm_driver', 'on_shutdown', bl.ON_SHUTDOWN)):
        assert tuple(spec(node, name).choices) == tuple(choices), (node, name)
    ik, plan = IkSettings(), PlannerSettings()
    for name in ('start_mode', 'position_gain', 'posture_gain', 'arm_weight', 'base_weight',
                 'damping', 'singular_threshold', 'limit_margin', 'limit_gain'):
        assert spec('trajectory_node', name).default == getattr(ik, name), name
    for name in ('approach_velocity', 'approach_turn_rate', 'approach_min_duration'):
        assert spec('trajectory_node', name).default == getattr(plan, name), name
    for name, value in (('wheel_encoder_cpr', sensors.WHEEL_ENCODER_CPR),
                        ('arm_position_cpr', sensors.MX64_POSITION_CPR),
                        ('arm_velocity_unit_rpm', sensors.MX64_VELOCITY_UNIT_RPM),
                        ('wheel_sample_period', lt.MCU_TELEMETRY_PERIOD),
                        ('wheel_state_latency', lt.WHEEL_STATE_LATENCY),
                        ('wheel_command_latency', lt.WHEEL_COMMAND_LATENCY),
                        ('arm_sample_period', lt.ARM_BUS_PERIOD),
                        ('arm_state_latency', lt.ARM_STATE_LATENCY),
                        ('arm_command_latency', lt.ARM_COMMAND_LATENCY)):
        assert spec('pybullet_sim', name).default == value, name
    # the datasheet torque constant the driver's [] default means (docs/dynamixel_arm_driver.md)
    assert ct.model('MX-64', 2.0).torque_constant == pytest.approx(1.463)


def test_common_parameters_are_every_node_s():
    assert [s.name for s in specs(COMMON)] == ['executor', 'thread_priority', 'use_sim_time',
                                               'start_type_description_service']
    for node in NODES:
        assert set(resolve(node)) == {s.name for s in specs(node)} | {
            s.name for s in specs(COMMON)}


@pytest.mark.parametrize('body, words', [
    ({'type': 'float', 'default_value': 1.0, 'description': 'x'}, 'type'),
    ({'type': 'string', 'default_value': 'a', 'description': 'x',
      'validation': {'bounds<>': [0, 1]}}, 'do not apply'),
    ({'type': 'double_array', 'default_value': [1.0], 'description': 'x',
      'validation': {'bounds<>': [0.0, 1.0]}}, 'does not apply'),
    ({'type': 'double', 'default_value': 1.0, 'description': 'x',
      'validation': {'vdc_mm_control::no_such': []}}, 'unknown validator'),
    ({'type': 'double', 'default_value': 1.0, 'description': 'x',
      'validation': {'bounds<>': [0.0]}}, '2 argument'),
    ({'type': 'double', 'default_value': 1.0}, 'description'),
    ({'type': 'double', 'default_value': 1.0, 'description': 'x', 'unit': 'm'}, 'unknown keys'),
])
def test_malformed_spec_entries_are_refused(body, words):
    with pytest.raises(SpecError, match=words):
        parse_entry('n', 'p', body)


def test_rcl_scalar_rules_by_hand():
    assert scalar_value('1e-4', False) == 1e-4 and scalar_value('1e-4', True) == '1e-4'
    assert scalar_value('010', False) == 8 and scalar_value('0x1F', False) == 31
    assert scalar_value('Yes', False) is True and scalar_value('off', False) is False
    assert scalar_value('1e999', False) == '1e999' and math.isnan(scalar_value('.nan', False))


def test_vdc_params_show_names_what_is_wrong(tmp_path, capsys):
    vdc_params = tool.main
    f = tmp_path / 'gains.yaml'
    f.write_text('vdc_controller:\n  ros__parameters:\n    bandwidth: 12.5\n')
    assert vdc_params(['show', 'vdc_controller', '--params-file', str(f)]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith('bandwidth'))
    assert '12.5' in line and 'gains.yaml' in line
    assert vdc_params(['show', 'no_such_node']) == 2
    assert 'no_such_node' in capsys.readouterr().err
    assert vdc_params(['show', 'vdc_controller', '--params-file', str(tmp_path / 'x')]) == 2
    assert 'x' in capsys.readouterr().err
    assert vdc_params(['show', '--help']) == 0
