"""One home for each parameter default: the node's ParamSpecs (``PARAMETERS`` of its
module). No package YAML, experiment file or analysis repeats one, and an experiment
file is checked against the same specs before anything starts.
"""
from __future__ import annotations

import ast
import dataclasses
import importlib
from pathlib import Path
from typing import Any

import pytest
import yaml

pytest.importorskip('rclpy')  # the node modules import rclpy (no ROS graph needed)

from ilc_motion.errors import ExperimentError  # noqa: E402
from ilc_motion.experiment import (NODE_NAMES, SHARED_PARAMETERS, ExperimentConfig,  # noqa: E402
                                   check_shared_parameters, merge_node_overrides,
                                   node_defaults, resolve_shared)

ROOT = Path(__file__).resolve().parents[4]
SRC = ROOT / 'ros_ws' / 'src'
#: module declaring the parameters of each package config file (config/<node>.yaml)
CONFIG_MODULES = {
    'slider_sim': 'slider_sim.sim_params',
    'jtc_sim': 'slider_sim.jtc_sim_node',
    'trajectory_server': 'trajectory_server.trajectory_server_node',
    'pd_controller': 'ilc_controller.pd_controller_params',
    'ilc_learner': 'ilc_controller.ilc_learner_node',
    'jtc_learner': 'ilc_controller.jtc_learner_node',
}
PACKAGE_YAMLS = sorted(SRC.glob('*/config/*.yaml'))
EXPERIMENT_YAMLS = sorted((ROOT / 'scripts' / 'config').glob('*.yaml'))


def _defaults(module: str) -> dict[str, Any]:
    return {s.name: s.default for s in importlib.import_module(module).PARAMETERS}


def _same(a: Any, b: Any) -> bool:
    return type(a) is type(b) and a == b or (
        isinstance(a, (int, float)) and isinstance(b, (int, float))
        and not isinstance(a, bool) and not isinstance(b, bool) and float(a) == float(b))


def package_yaml_copies(path: Path) -> list[str]:
    """Parameters a package YAML sets to the value the node's spec already gives."""
    defaults = _defaults(CONFIG_MODULES[path.stem])
    doc = yaml.safe_load(path.read_text()) or {}
    copies = []
    for section in doc.values():
        params = (section or {}).get('ros__parameters') or {}
        copies += [f'{path.name}: {k} = {v!r}' for k, v in params.items()
                   if k in defaults and _same(v, defaults[k])]
    return copies


def experiment_copies(path: Path) -> list[str]:
    """Keys of an experiment file set to a default: of ExperimentConfig, of a node's spec
    (``nodes:``), or of a shared quantity (``shared:``).
    """
    raw = yaml.safe_load(path.read_text()) or {}
    config_defaults = {f.name: f.default for f in dataclasses.fields(ExperimentConfig)
                       if f.default is not dataclasses.MISSING}
    copies = [f'{k} = {v!r}' for k, v in raw.items()
              if k in config_defaults and _same(v, config_defaults[k])]
    for node, params in (raw.get('nodes') or {}).items():
        defaults = node_defaults(node)
        copies += [f'nodes.{node}.{k} = {v!r}' for k, v in (params or {}).items()
                   if k in defaults and _same(v, defaults[k])]
    shared_defaults = resolve_shared({}, {n: node_defaults(n) for n in NODE_NAMES})
    copies += [f'shared.{k} = {v!r}' for k, v in (raw.get('shared') or {}).items()
               if k in shared_defaults and _same(v, shared_defaults[k])]
    return copies


def literal_defaults(source: str) -> list[str]:
    """Dict literals in ``source`` that map a node parameter's name to a constant (a
    second table of defaults, like the analysis's old ``DEFAULTS``).
    """
    names = {name for node in NODE_NAMES for name in node_defaults(node)}
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if (isinstance(key, ast.Constant) and key.value in names
                        and isinstance(value, ast.Constant)):
                    found.append(f'line {key.lineno}: {key.value!r}: {value.value!r}')
    return found


def test_every_config_file_has_a_spec() -> None:
    assert PACKAGE_YAMLS and {p.stem for p in PACKAGE_YAMLS} <= set(CONFIG_MODULES)


@pytest.mark.parametrize('path', PACKAGE_YAMLS, ids=[p.stem for p in PACKAGE_YAMLS])
def test_package_yaml_repeats_no_default(path: Path) -> None:
    assert package_yaml_copies(path) == []


@pytest.mark.parametrize('path', EXPERIMENT_YAMLS, ids=[p.stem for p in EXPERIMENT_YAMLS])
def test_experiment_file_repeats_no_default(path: Path) -> None:
    assert experiment_copies(path) == []
    ExperimentConfig.from_yaml(path)  # and it passes the specs


@pytest.mark.parametrize('module', ['design_analysis', 'design_config', 'design_law',
                                    'design_parser', 'design_result'])
def test_the_analysis_has_no_table_of_defaults(module: str) -> None:
    import importlib
    source = Path(importlib.import_module(f'ilc_motion.{module}').__file__).read_text()
    assert literal_defaults(source) == []
    assert 'DEFAULTS' not in source


def test_the_checks_find_a_copy(tmp_path: Path) -> None:
    """The checks above are not vacuous: each finds a repeated default."""
    pkg = tmp_path / 'pd_controller.yaml'
    pkg.write_text('/**:\n  ros__parameters:\n    kp_a_per_m: 207.8\n    kd_as_per_m: 5.0\n')
    assert package_yaml_copies(pkg) == ['pd_controller.yaml: kp_a_per_m = 207.8']
    exp = tmp_path / 'exp.yaml'
    exp.write_text('name: x\ntrial_timeout_s: 60.0\nshared:\n  dt_s: 0.001\n'
                   'nodes:\n  ilc_learner:\n    kd_s: 0.0128\n    lead_samples: 2\n')
    assert experiment_copies(exp) == ['trial_timeout_s = 60.0', 'nodes.ilc_learner.kd_s = 0.0128',
                                      'shared.dt_s = 0.001']
    assert literal_defaults("D = {'mass_kg': 0.3, 'other': 1}") == ["line 1: 'mass_kg': 0.3"]


def test_shared_quantities_have_one_default() -> None:
    """dt_s, current_limit_a and joint_names: every node that declares one has the same
    default (ilc_motion_common.sampling / .limits / .params).
    """
    from ilc_motion_common.limits import DEFAULT_CURRENT_LIMIT_A
    from ilc_motion_common.params import JOINT_NAMES_SPEC
    from ilc_motion_common.sampling import DEFAULT_DT_S
    assert resolve_shared({}, {n: node_defaults(n) for n in NODE_NAMES}) == {
        'dt_s': DEFAULT_DT_S, 'current_limit_a': DEFAULT_CURRENT_LIMIT_A,
        'joint_names': JOINT_NAMES_SPEC.default}
    drifted = {n: node_defaults(n) for n in NODE_NAMES}
    drifted['slider_sim'] = dict(drifted['slider_sim'], dt_s=0.002)
    with pytest.raises(ExperimentError, match='dt_s must be the same for trajectory_server, '
                       'slider_sim, but their defaults differ'):
        resolve_shared({}, drifted)
    assert resolve_shared({'dt_s': 0.002}, drifted)['dt_s'] == 0.002


def test_experiment_file_checked_against_the_specs(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('nodes:\n  pd_controller:\n    kp_a_per_m: fast\n    kd_as_per_mm: 1.0\n'
                   '  ilc_learner:\n    lead_samples: -1\n    law: magic\n  robot: {}\n')
    with pytest.raises(ExperimentError) as err:
        ExperimentConfig.from_yaml(bad)
    text = str(err.value)
    assert text.startswith(f'{bad}: invalid parameters')
    for part in ("nodes.pd_controller.kp_a_per_m = 'fast' has type string, expected double",
                 'nodes.pd_controller.kd_as_per_mm: unknown parameter (did you mean '
                 'kd_as_per_m?)', 'nodes.ilc_learner.lead_samples = -1 is out of range',
                 "nodes.ilc_learner.law = 'magic' is not one of", 'nodes.robot: unknown node'):
        assert part in text
    ok = tmp_path / 'ok.yaml'
    ok.write_text('nodes:\n  pd_controller:\n    kp_a_per_m: 250\n')  # an int for a double
    assert ExperimentConfig.from_yaml(ok).nodes == {'pd_controller': {'kp_a_per_m': 250}}


def test_shared_quantities_are_set_once_at_experiment_level(tmp_path: Path) -> None:
    twice = tmp_path / 'twice.yaml'
    twice.write_text('nodes:\n  slider_sim:\n    dt_s: 0.002\n')
    with pytest.raises(ExperimentError, match=r'nodes.slider_sim.dt_s: dt_s is shared by '
                       r'trajectory_server, slider_sim: set it once under shared:'):
        ExperimentConfig.from_yaml(twice)
    once = tmp_path / 'once.yaml'
    once.write_text('shared:\n  dt_s: 0.002\n')
    config = ExperimentConfig.from_yaml(once)
    assert check_shared_parameters(config)['dt_s'] == 0.002
    from ilc_motion.experiment import node_specs
    _, effective = node_specs(config, tmp_path / 'run')
    assert {node: effective[node]['dt_s'] for node in SHARED_PARAMETERS['dt_s']} == {
        'trajectory_server': 0.002, 'slider_sim': 0.002}
    with pytest.raises(ExperimentError, match=r'--set: invalid parameters:\n  - shared.dt_s = '
                       r'0.0 is out of range'):
        merge_node_overrides(config, {'shared': {'dt_s': 0.0}})
    with pytest.raises(ExperimentError, match='shared.mass_kg: not a shared quantity'):
        merge_node_overrides(config, {'shared': {'mass_kg': 0.4}})
    merged = merge_node_overrides(config, {'shared': {'dt_s': 0.0005},
                                           'slider_sim': {'mass_kg': 0.4}})
    assert merged.shared == {'dt_s': 0.0005} and merged.nodes['slider_sim'] == {'mass_kg': 0.4}


#: Settings dataclasses that hold defaults of node parameters: node -> {parameter name
#: prefix: dataclass}; ``<prefix><field>`` is the parameter of that field.
SETTINGS = {
    'ilc_learner': {'': ('ilc_controller.ilc', 'ILCSettings'),
                    'divergence_': ('ilc_controller.divergence', 'DivergenceSettings'),
                    'norm_optimal_': ('ilc_controller.laws', 'NormOptimalSettings'),
                    'gradient_': ('ilc_controller.laws', 'GradientSettings'),
                    'inverse_': ('ilc_controller.laws', 'InverseSettings'),
                    'model_free_': ('ilc_controller.laws', 'ModelFreeSettings')},
    'pd_controller': {'lffc_': ('ilc_controller.lffc', 'LFFCSettings')},
    'slider_sim': {'disturbance_': ('ilc_model.disturbance', 'VaryingDisturbance')},
}


def spec_literals_of_settings(node: str, source: str) -> list[str]:
    """ParamSpecs in ``source`` whose default is a literal although a settings dataclass
    of the node holds that default (it must be taken from the dataclass).
    """
    fields: dict[str, str] = {}
    for prefix, (module, name) in SETTINGS.get(node, {}).items():
        cls = getattr(importlib.import_module(module), name)
        fields.update({prefix + f.name: f'{name}.{f.name}' for f in dataclasses.fields(cls)
                       if f.default is not dataclasses.MISSING})
    found = []
    for call in ast.walk(ast.parse(source)):
        if (isinstance(call, ast.Call) and getattr(call.func, 'id', None) == 'ParamSpec'
                and len(call.args) >= 2 and isinstance(call.args[0], ast.Constant)
                and isinstance(call.args[1], ast.Constant) and call.args[0].value in fields):
            found.append(f'{call.args[0].value}: {call.args[1].value!r} repeats '
                         f'{fields[call.args[0].value]}')
    return found


@pytest.mark.parametrize('node', sorted(SETTINGS))
def test_node_specs_take_defaults_from_the_settings_dataclasses(node: str) -> None:
    from ilc_motion.experiment import NODE_MODULES
    module = importlib.import_module(NODE_MODULES[node])
    assert spec_literals_of_settings(node, Path(module.__file__).read_text()) == []
    assert spec_literals_of_settings(
        'ilc_learner', "ParamSpec('kd_s', 0.0128, 'd')\nParamSpec('enabled', True, 'd')") == [
            'kd_s: 0.0128 repeats ILCSettings.kd_s']
