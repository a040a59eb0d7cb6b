"""A component container: several of the graph's nodes in one process (ROS 2 composition).

On a two-core machine one process per node of a multi-vehicle graph (a planner and a controller
per vehicle) is more processes than cores, and every process wakes for every odometry message.
The container carries several nodes, each in its own namespace with its own parameters, under
one executor (parameter services, timers, ``/clock``) and one hot-path loop
(:func:`apf_msgs_py.hot_path.spin_hot_paths`), the way ``component_container`` does in C++.

The nodes are named by their graph name (``apf_planner``, ``quad_controller``) and loaded by
module path (:data:`COMPONENTS`, as pluginlib loads a class by name), so this package imports none
of them. Each node gets the installed params file of its package (its ``ros__parameters``), then
the spec's overrides, and the spec's remappings; global command-line arguments do not apply to
the components.

Spec (JSON, ``--spec FILE``)::

    [{"node": "apf_planner", "namespace": "/uav1", "params": {"neighbours": "/uav2/odom"},
      "remap": {"obstacles": "/obstacles"}}, ...]

The process exits like a single node (:func:`apf_msgs_py.runtime.run_node`): a parameter a node
refuses stops it with one line and exit status 1; SIGINT or SIGTERM stop every node cleanly.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
from pathlib import Path
import signal
import sys
from typing import Any

from ament_index_python.packages import get_package_share_directory
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
import yaml

from apf_msgs_py.core.parameters import ParameterValueError
from apf_msgs_py.hot_path import spin_hot_paths

COMPONENTS = {
    'apf_planner': ('apf_planner', 'apf_planner.node', 'ApfPlannerNode'),
    'quad_controller': ('quad_controller', 'quad_controller.node', 'QuadControllerNode'),
}
"""Graph node name -> (package, module, class) of the nodes a container may carry."""


def installed_params(package: str, node: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node`` in ``package``'s installed params file."""
    path = Path(get_package_share_directory(package)) / 'config' / f'{package}.yaml'
    data = yaml.safe_load(path.read_text()) or {}
    return dict((data.get(node) or {}).get('ros__parameters') or {})


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f'{prefix}.{k}' if prefix else str(k), v, out)
    else:
        out[prefix] = value


def component_node(entry: dict[str, Any]) -> Node:
    """Create the node of one spec entry (its class, namespace, parameters, remappings)."""
    name = entry['node']
    if name not in COMPONENTS:
        raise ValueError(f'component {name!r}: a container carries {sorted(COMPONENTS)}')
    package, module, cls = COMPONENTS[name]
    factory = getattr(importlib.import_module(module), cls)
    values: dict[str, Any] = {}
    _flatten('', installed_params(package, name), values)
    _flatten('', dict(entry.get('params') or {}), values)
    overrides = [Parameter(k, value=list(v) if isinstance(v, tuple) else v)
                 for k, v in values.items()]
    cli = ['--ros-args']
    for src, dst in dict(entry.get('remap') or {}).items():
        cli += ['-r', f'{src}:={dst}']
    node: Node = factory(namespace=entry.get('namespace', ''), parameter_overrides=overrides,
                         cli_args=cli, use_global_arguments=False)
    return node


def run_container(spec: list[dict[str, Any]], args: list[str] | None = None) -> None:
    """Create every node of ``spec`` and spin them together until shutdown."""
    rclpy.init(args=args)
    nodes: list[Node] = []
    refused = False
    try:
        for entry in spec:
            nodes.append(component_node(entry))
        spin_hot_paths(nodes)
    except ParameterValueError as exc:
        refused = True
        get_logger('container').fatal(f'parameter refused: {exc}')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    if refused:
        raise SystemExit(1)


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``component_container``."""
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog=os.path.basename(sys.argv[0] or 'container'),
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--spec', type=Path, required=True, help='JSON list of components')
    args, rest = parser.parse_known_args(argv)
    run_container(json.loads(args.spec.read_text()), rest)


if __name__ == '__main__':
    main()
