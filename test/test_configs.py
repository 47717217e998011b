"""
The shipped configuration and the stack description.

Every YAML key must be a declared parameter with a valid value, and the stack description that
``vdc_stack``, ``vdc_run_scenario`` and ``launch/sim.launch.py`` share must resolve.

ROS 2 silently ignores a parameter that a node does not declare, so a typo in a YAML file would
otherwise go unnoticed; here each key is checked against the node's ``SPECS``.
"""

import importlib
import pathlib

import pytest
from vdc_mm_control.ros_common.node_main import EXECUTOR_SPEC
from vdc_mm_control.ros_common.params import check_value, coerce
from vdc_mm_control.tools.stack_description import (load_stack, merged_parameters,
                                                    NODE_MODULES, overrides_yaml,
                                                    parse_overrides)
import yaml

CONFIG = pathlib.Path(__file__).resolve().parent.parent / 'config'
COMMON = {'use_sim_time', 'executor', 'qos_overrides'}


def specs_of(node: str) -> dict:
    module = importlib.import_module(NODE_MODULES[node])
    specs = {s.name: s for s in module.SPECS}
    specs.setdefault('executor', EXECUTOR_SPEC)
    return specs


def parameter_files():
    files = []
    for path in sorted(CONFIG.glob('*.yaml')):
        doc = yaml.safe_load(path.read_text())
        if isinstance(doc, dict) and 'nodes' not in doc:
            files.append(path)
    return files


@pytest.mark.parametrize('path', parameter_files(), ids=lambda p: p.name)
def test_every_key_is_a_declared_parameter_with_a_valid_value(path):
    doc = yaml.safe_load(path.read_text())
    for section, body in doc.items():
        params = body['ros__parameters']
        nodes = list(NODE_MODULES) if section == '/**' else [section]
        for node in nodes:
            specs = specs_of(node)
            lengths = {k: len(v) for k, v in params.items() if isinstance(v, list)}
            for name, value in params.items():
                if section == '/**' and name not in specs:
                    assert name in COMMON, f'{path.name}: /** sets unknown {name!r}'
                    continue
                if name in ('use_sim_time', 'qos_overrides'):
                    continue
                assert name in specs, f'{path.name}: {node} does not declare {name!r}'
                spec = specs[name]
                if value == [] and spec.ptype.name.endswith('ARRAY'):
                    continue
                reason = check_value(spec, coerce(spec, value), lengths)
                assert reason is None, f'{path.name}: {node}.{name}: {reason}'


def test_node_configs_exist_for_every_node():
    for node in NODE_MODULES:
        doc = yaml.safe_load((CONFIG / f'{node}.yaml').read_text())
        assert node in doc, f'config/{node}.yaml must be keyed by the node name'


def test_sim_stack_description():
    entries = load_stack('sim_stack.yaml', 'paper_scenario.yaml')
    assert [e.executable for e in entries] == ['pybullet_sim', 'vdc_controller',
                                               'trajectory_node']
    for e in entries:
        assert pathlib.Path(e.param_files[0]).name == f'{e.executable}.yaml'
        assert pathlib.Path(e.param_files[-1]).name == 'paper_scenario.yaml'
    ctrl = merged_parameters(entries[1])
    assert ctrl['control_mode'] == 'on_state'      # the scenario overrides the node's YAML
    assert ctrl['use_sim_time'] is True and ctrl['executor'] == 'events'   # from /**
    traj = merged_parameters(entries[2])
    assert traj['waypoints'] == [0.14, -0.02, 0.4214, 7.8, -0.28, 0.4759]


def test_overrides_come_last(tmp_path):
    overrides = parse_overrides(['vdc_controller.controller_type=pd',
                                 'pybullet_sim.payload_mass=0.5', '/**.use_sim_time=false'])
    assert overrides == {'vdc_controller': {'controller_type': 'pd'},
                         'pybullet_sim': {'payload_mass': 0.5},
                         '/**': {'use_sim_time': False}}
    f = tmp_path / 'o.yaml'
    f.write_text(overrides_yaml(overrides))
    entries = load_stack('sim_stack.yaml', 'paper_scenario.yaml', str(f))
    assert merged_parameters(entries[1])['controller_type'] == 'pd'
    assert merged_parameters(entries[0])['payload_mass'] == 0.5
    assert merged_parameters(entries[0])['use_sim_time'] is False


@pytest.mark.parametrize('item', ['no_equals', 'nodot=1', '.param=1', 'node.=1'])
def test_bad_override_is_refused(item):
    with pytest.raises(ValueError):
        parse_overrides([item])


def test_bad_stack_file(tmp_path):
    f = tmp_path / 's.yaml'
    f.write_text('nodes:\n  - executable: no_such_node\n')
    with pytest.raises(ValueError, match='no_such_node'):
        load_stack(str(f))
    with pytest.raises(FileNotFoundError):
        load_stack('missing_stack.yaml')
