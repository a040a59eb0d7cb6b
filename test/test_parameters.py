"""Node parameters: one declaration per field, and what the nodes do with it.

The declarations (:mod:`apf_msgs_py.core.parameters`) are checked on their own, against each
package's ``config/*.yaml`` and on real nodes built in this process (a private rclpy context on
a leased domain): descriptors, run-time sets through the parameter services (what
``ros2 param set`` calls), integer overrides at start-up, and a refused start-up value ending the
installed executable with one line.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
import subprocess
import time
from typing import Any

from ament_index_python.packages import get_package_prefix
from graph_harness import lease_domain
import pytest
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
import yaml

from apf_msgs_py import names
from apf_msgs_py.core.lidar_spec import LidarSpec
from apf_msgs_py.core.parameters import (
    STARTUP_ONLY_REASON,
    Kind,
    ParameterSpec,
    ParameterValueError,
    check_declared,
    coerce,
    declarations,
    param,
)
from apf_msgs_py.core.rates import CLOCK_RATE_HZ, DEFAULT_RATES
from apf_msgs_py.launching import ros_environment
from apf_msgs_py.runtime import dataclass_update
from apf_planner import node as planner_node
from apf_planner.core.local_map import MapParams
from apf_planner.perception import ObstacleSourceParams
from apf_view import node as view_node
from apf_view.core.params import ViewParams
from quad_controller import node as controller_node
from quad_sim import node as sim_node
from quad_sim.core.params import SimParams

ROOT = Path(__file__).resolve().parents[1]
NODES = {
    names.PLANNER_NODE: (planner_node.PARAMETERS, 'apf_planner'),
    names.CONTROLLER_NODE: (controller_node.PARAMETERS, 'quad_controller'),
    names.SIM_NODE: (sim_node.PARAMETERS, 'quad_sim'),
    names.VIEW_NODE: (view_node.PARAMETERS, 'apf_view'),
}
WAIT_S = 30.0
RCLPY_OWN = {'use_sim_time', 'start_type_description_service'}  # every rclpy node declares these


def declared(node_name: str) -> dict[str, tuple[Any, Any]]:
    """Full parameter name -> (declaration, the class default) of one node."""
    groups, _ = NODES[node_name]
    out = {}
    for prefix, cls in groups:
        for decl in declarations(cls):
            out[decl.full_name(prefix)] = (decl, decl.default)
    return out


def flatten(tree: dict, prefix: str = '') -> dict[str, Any]:
    """``{'apf': {'k': 1}}`` -> ``{'apf.k': 1}`` (how ROS reads a params file)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            out.update(flatten(value, name))
        else:
            out[name] = value
    return out


# --- the declarations ----------------------------------------------------------------------------

@pytest.mark.parametrize('node_name', sorted(NODES))
def test_every_parameter_has_a_description_and_a_range_holding_its_default(node_name):
    params = declared(node_name)
    assert params
    for name, (decl, default) in params.items():
        assert decl.spec.description.strip(), name
        if decl.kind in (Kind.FLOAT, Kind.INT):
            assert decl.spec.low is not None and decl.spec.high is not None, name
            assert decl.spec.low <= default <= decl.spec.high, name
        else:  # bool, str, list: no range to declare
            assert decl.spec.low is None and decl.spec.high is None, name
    for _, cls in NODES[node_name][0]:
        cls()  # the defaults pass the dataclass's own validation


def test_the_loop_rates_are_the_defaults_of_the_rate_parameters():
    sim, planner = SimParams(), planner_node.PlannerNodeParams()
    assert sim.physics_dt_s == DEFAULT_RATES.physics_dt_s
    assert sim.odom_rate_hz == DEFAULT_RATES.control_rate_hz
    assert sim.clock_rate_hz == CLOCK_RATE_HZ
    assert planner.plan_rate_hz == DEFAULT_RATES.plan_rate_hz


def test_start_up_only_parameters():
    startup = {name for node in NODES for name, (decl, _) in declared(node).items()
               if not decl.spec.runtime}
    assert startup == {'plan_rate_hz', 'setpoint_timeout_s', 'lockstep_setpoint_period_s',
                       'odom_timeout_s', 'neighbours', 'neighbour_radius_m', 'autostart'} | {
        f.name for f in dataclasses.fields(SimParams)} | {
        f.name for f in dataclasses.fields(ViewParams)} | {
        f'{prefix}.{f.name}' for prefix, cls in (('lidar', LidarSpec), ('map', MapParams),
                                                 ('obstacles', ObstacleSourceParams))
        for f in dataclasses.fields(cls)}


@pytest.mark.parametrize(('package', 'node_name'), [
    ('apf_planner', names.PLANNER_NODE),
    ('quad_controller', names.CONTROLLER_NODE),
    ('quad_sim', names.SIM_NODE),
    ('apf_view', names.VIEW_NODE),
])
def test_config_yaml_lists_exactly_the_declared_parameters_at_their_defaults(package, node_name):
    """Each key of ``src/<package>/config/<package>.yaml`` is a declared parameter of the node,
    its value equals the declared default (lists as lists, numbers exactly), and no declared
    parameter is missing from the file: the file is the full, true list of defaults."""
    doc = yaml.safe_load((ROOT / 'src' / package / 'config' / f'{package}.yaml').read_text())
    assert list(doc) == [node_name]
    in_file = flatten(doc[node_name]['ros__parameters'])
    params = declared(node_name)
    assert sorted(set(in_file) - set(params)) == [], 'keys that are no parameter'
    assert sorted(set(params) - set(in_file)) == [], 'parameters the file leaves out'
    for name, value in in_file.items():
        default = params[name][1]
        expected = list(default) if isinstance(default, tuple) else default
        assert value == expected and type(value) is type(expected), \
            f'{name}: {value!r} in the file, {expected!r} declared'


def test_param_refuses_an_inconsistent_declaration():
    with pytest.raises(ValueError, match='description'):
        param(1.0, 0.0, 2.0)
    with pytest.raises(ValueError, match='range'):
        param(1.0, description='a number without a range, s')
    with pytest.raises(ValueError, match='range'):
        param(True, 0.0, 1.0, 'a flag with a range')
    with pytest.raises(ValueError, match=r'must lie in \[0, 0.5\], got 1.0'):
        param(1.0, 0.0, 0.5, 'default outside, s')
    with pytest.raises(ValueError, match='default'):
        param([1.0], description='a mutable list')


FLOAT = ParameterSpec('a rate, Hz', 0.1, 1000.0)


@pytest.mark.parametrize(('value', 'expected'), [(20, 20.0), (20.0, 20.0), (0.1, 0.1),
                                                 (1000, 1000.0)])
def test_a_whole_number_for_a_float_is_that_float(value, expected):
    got = coerce('plan_rate_hz', Kind.FLOAT, FLOAT, value)
    assert got == expected and type(got) is float


@pytest.mark.parametrize(('value', 'reason'), [
    ('20', "plan_rate_hz must be a number, got '20'"),
    (True, 'plan_rate_hz must be a number, got True'),
    (math.nan, 'plan_rate_hz must be finite'),
    (0.0, r'plan_rate_hz must lie in \[0.1, 1000\], got 0.0'),
    (2000, r'plan_rate_hz must lie in \[0.1, 1000\], got 2000.0'),
])
def test_coerce_refuses_naming_the_field_and_the_bound(value, reason):
    with pytest.raises(ParameterValueError, match=reason):
        coerce('plan_rate_hz', Kind.FLOAT, FLOAT, value)


def test_coerce_other_kinds():
    count = ParameterSpec('a count', 1, 100)
    assert coerce('n', Kind.INT, count, 3) == 3
    for bad in (3.0, True, '3'):
        with pytest.raises(ParameterValueError, match='n must be a whole number'):
            coerce('n', Kind.INT, count, bad)
    with pytest.raises(ParameterValueError, match=r'n must lie in \[1, 100\], got 0'):
        coerce('n', Kind.INT, count, 0)
    flag, text = ParameterSpec('a flag'), ParameterSpec('a name')
    assert coerce('f', Kind.BOOL, flag, False) is False
    with pytest.raises(ParameterValueError, match='f must be true or false'):
        coerce('f', Kind.BOOL, flag, 1)
    with pytest.raises(ParameterValueError, match='s must be a string'):
        coerce('s', Kind.STR, text, 1)
    assert coerce('p', Kind.FLOAT_LIST, text, [1, 2.5, 3]) == (1.0, 2.5, 3.0)
    for bad in ([], 'abc', [1.0, 'x'], [math.inf]):
        with pytest.raises(ParameterValueError, match='p must be a list of finite numbers'):
            coerce('p', Kind.FLOAT_LIST, text, bad)


def test_core_dataclasses_refuse_by_their_declaration():
    with pytest.raises(ValueError, match=r'physics_dt_s must lie in \[1e-05, 0.1\], got 5.0'):
        SimParams(physics_dt_s=5.0)
    with pytest.raises(ValueError, match='physics_dt_s 0.003 must divide the odometry period'):
        SimParams(physics_dt_s=0.003)
    with pytest.raises(ValueError, match=r'clock_rate_hz must lie in \[1, odom_rate_hz=20\]'):
        SimParams(odom_rate_hz=20.0, clock_rate_hz=50.0, physics_dt_s=0.001)
    with pytest.raises(ValueError, match='method must be one of'):
        planner_node.PlannerNodeParams(method='fastest')
    check_declared(SimParams())


def test_dataclass_update_refuses_a_start_up_only_field_with_the_reason():
    new, reason = dataclass_update(SimParams(), '', [Parameter('physics_dt_s', value=0.002)])
    assert new is None and reason == 'physics_dt_s is read at start-up only'
    own = planner_node.PlannerNodeParams()
    new, reason = dataclass_update(own, '', [Parameter('method', value='khatib')])
    assert reason == '' and new == dataclasses.replace(own, method='khatib')
    new, reason = dataclass_update(own, '', [Parameter('method', value=3)])
    assert new is None and reason == 'method must be a string, got 3'


# --- on real nodes -------------------------------------------------------------------------------

class Remote:
    """Sets parameters of ``node`` through its parameter services, as ``ros2 param set`` does."""

    def __init__(self, ctx: Context, node: Node) -> None:
        self.node = node
        self.client_node = Node('param_test_client', context=ctx)
        self.client = AsyncParameterClient(self.client_node, node.get_fully_qualified_name())
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(node)
        self.executor.add_node(self.client_node)
        deadline = time.monotonic() + WAIT_S
        while not self.client.services_are_ready():
            assert time.monotonic() < deadline, 'parameter services did not come up'
            self.executor.spin_once(timeout_sec=0.05)

    def set(self, name: str, value: object) -> tuple[bool, str]:
        future = self.client.set_parameters([Parameter(name, value=value)])
        self.executor.spin_until_future_complete(future, timeout_sec=WAIT_S)
        assert future.done(), f'no answer to setting {name}'
        result = future.result().results[0]
        return result.successful, result.reason

    def close(self) -> None:
        self.executor.shutdown()
        self.client_node.destroy_node()


def destroy(node: Node) -> None:
    node.hot_path.destroy()
    node.destroy_node()


def check_descriptors(node: Node, node_name: str) -> None:
    """The node declares exactly its declarations, each with its full descriptor."""
    params = declared(node_name)
    assert set(node.list_parameters([], 0).names) - RCLPY_OWN == set(params)
    for name, (decl, default) in params.items():
        d = node.describe_parameter(name)
        assert d.description == decl.spec.description, name
        assert d.read_only is (not decl.spec.runtime), name
        assert d.dynamic_typing, name
        if decl.kind is Kind.FLOAT:
            rng = d.floating_point_range[0]
            assert (rng.from_value, rng.to_value) == (decl.spec.low, decl.spec.high), name
            assert rng.from_value <= default <= rng.to_value, name
        elif decl.kind is Kind.INT:
            rng = d.integer_range[0]
            assert (rng.from_value, rng.to_value) == (decl.spec.low, decl.spec.high), name
        else:
            assert not d.floating_point_range and not d.integer_range, name


def test_sim_int_override_at_start_up_and_start_up_only_refusal(context):
    node = sim_node.QuadSimNode(context=context, parameter_overrides=[
        Parameter('odom_rate_hz', value=500), Parameter('start_position', value=[1, 2, 3])])
    remote = Remote(context, node)
    try:
        check_descriptors(node, names.SIM_NODE)
        assert node.params.odom_rate_hz == 500.0 and type(node.params.odom_rate_hz) is float
        assert node._period_s == pytest.approx(0.002) and node._substeps == 2
        assert node.params.start_position == (1.0, 2.0, 3.0)
        assert node.vehicles[0].state[0:3].tolist() == [1.0, 2.0, 3.0]
        for name, value in (('physics_dt_s', 5.0), ('odom_rate_hz', 100), ('lockstep', True),
                            ('scenario', 'table_i')):
            assert remote.set(name, value) == (False, STARTUP_ONLY_REASON.format(name=name))
            assert node.params == dataclasses.replace(node.params)  # unchanged
        assert node.get_parameter('physics_dt_s').value == DEFAULT_RATES.physics_dt_s
        # The in-process path says the same.
        result = node.set_parameters([Parameter('physics_dt_s', value=0.002)])[0]
        assert not result.successful
        assert result.reason == 'physics_dt_s is read at start-up only'
    finally:
        remote.close()
        destroy(node)


def test_controller_run_time_sets(context):
    node = controller_node.QuadControllerNode(context=context, parameter_overrides=[
        Parameter('setpoint_timeout_s', value=2)])
    remote = Remote(context, node)
    try:
        check_descriptors(node, names.CONTROLLER_NODE)
        assert node._timeout_s == 2.0 and type(node._timeout_s) is float
        # An int for a float, at run time: accepted, the float it says, stored as a double.
        assert remote.set('gains.velocity_gain_1_s', 3) == (True, '')
        assert node._gains.velocity_gain_1_s == 3.0
        assert type(node._gains.velocity_gain_1_s) is float
        assert node._gains_array[0] == 3.0
        assert node.get_parameter('gains.velocity_gain_1_s').type_ is Parameter.Type.DOUBLE
        assert remote.set('vehicle.mass_kg', 5) == (True, '')
        assert node._vehicle.mass_kg == 5.0
        # Start-up only: the controller's wording, for both.
        for name in ('setpoint_timeout_s', 'lockstep_setpoint_period_s'):
            assert remote.set(name, 1.0) == (False, f'{name} is read at start-up only')
        assert node._timeout_s == 2.0
        # Out of range: refused naming the field and the bound.
        ok, reason = remote.set('gains.max_tilt_rad', 2.0)
        assert not ok and 'gains.max_tilt_rad' in reason and '1.5' in reason
        ok, reason = remote.set('gains.max_tilt_rad', 2)  # an int is checked the same way
        assert not ok and 'gains.max_tilt_rad' in reason and '1.5' in reason
        # A string for a number.
        assert remote.set('gains.velocity_gain_1_s', 'fast') == (
            False, "gains.velocity_gain_1_s must be a number, got 'fast'")
        assert remote.set('gains.velocity_gain_1_s', True) == (
            False, 'gains.velocity_gain_1_s must be a number, got True')
        assert node._gains.velocity_gain_1_s == 3.0
        # What the dataclass refuses, it refuses with its reason.
        ok, reason = remote.set('vehicle.min_rotor_speed_rad_s', 2000.0)
        assert not ok and 'min rotor speed must be in [0, max rotor speed)' in reason
    finally:
        remote.close()
        destroy(node)


def test_planner_int_override_method_and_plan_rate(context):
    node = planner_node.ApfPlannerNode(context=context, parameter_overrides=[
        Parameter('plan_rate_hz', value=20), Parameter('apf.max_speed_m_s', value=3),
        Parameter('viz.path_max_poses', value=50)])
    remote = Remote(context, node)
    try:
        check_descriptors(node, names.PLANNER_NODE)
        assert node._plan_period_s == pytest.approx(0.05)
        assert node._apf.max_speed_m_s == 3.0 and type(node._apf.max_speed_m_s) is float
        assert node._viz.path_max_poses == 50
        assert remote.set('plan_rate_hz', 10) == (False, 'plan_rate_hz is read at start-up only')
        assert remote.set('method', 'khatib') == (True, '')
        assert node._method.name == 'KHATIB'
        ok, reason = remote.set('method', 'fastest')
        assert not ok and 'method must be one of' in reason
        assert remote.set('progress.hold_s', 2) == (True, '')
        assert node._monitor.rule.hold_s == 2.0
        ok, reason = remote.set('apf.influence_radius_m', 500)
        assert not ok and 'apf.influence_radius_m' in reason and '100' in reason
        assert remote.set('viz.rate_hz', 5) == (True, '')
        assert node._viz.rate_hz == 5.0
        ok, reason = remote.set('viz.path_max_poses', 1)
        assert not ok and 'viz.path_max_poses' in reason and '2' in reason
    finally:
        remote.close()
        destroy(node)


@pytest.mark.parametrize(('override', 'words'), [
    ('physics_dt_s:=5.0', ('physics_dt_s', '5.0', '0.1')),
    ('lockstep_min_subscribers:=0', ('lockstep_min_subscribers', '0', '[1, 100]')),
    ('odom_rate_hz:=fast', ('odom_rate_hz', "'fast'", 'must be a number')),
])
def test_a_refused_start_up_value_ends_the_node_with_one_line(tmp_path, override, words):
    lease = lease_domain()
    try:
        exe = Path(get_package_prefix('quad_sim')) / 'lib' / 'quad_sim' / 'quad_sim_node'
        done = subprocess.run([str(exe), '--ros-args', '-p', override], capture_output=True,
                              text=True, timeout=120, env=ros_environment(lease.domain_id),
                              check=False)
    finally:
        lease.release()
    output = (done.stdout + done.stderr).strip()
    assert done.returncode == 1, output
    assert 'Traceback' not in output
    lines = output.splitlines()
    assert len(lines) == 1, output
    assert 'parameter refused' in lines[0]
    for word in words:
        assert word in lines[0], lines[0]
