#!/usr/bin/env python3
"""Regenerate the generated blocks of ``docs/reference/`` from the code.

Usage::

    scripts/ros_env.sh python scripts/gen_reference.py           # rewrite the stale pages
    scripts/ros_env.sh python scripts/gen_reference.py --check   # exit 1 if any page is stale

The parameter tables come from each node's ``PARAMETERS`` (the ``param()`` declarations), the
topic table from ``apf_msgs_py.names`` and the graph's topics (``apf_msgs_py.recorder``), the QoS
profiles from ``apf_msgs_py.qos``; the prose around the blocks is left as it is
(``apf_experiments.reports.reference``). ``test/test_reference_docs.py`` fails while a page is
stale.

Exit code: 0 when every page is up to date (or was rewritten), 1 with ``--check`` when one is
stale, 2 when a page lacks a generated block.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
import sys

from apf_experiments.reports.reference import NodeParameters, reference_pages
from apf_msgs_py import fleet, names, qos
from apf_msgs_py.recorder import GRAPH_TOPICS, OPERATION_TOPICS, type_name
from apf_planner import node as planner_node
from apf_view import node as view_node
from quad_controller import node as controller_node
from quad_sim import node as sim_node

ROOT = Path(__file__).resolve().parents[1]
NODES = (NodeParameters(names.SIM_NODE, sim_node.PARAMETERS),
         NodeParameters(names.PLANNER_NODE, planner_node.PARAMETERS),
         NodeParameters(names.CONTROLLER_NODE, controller_node.PARAMETERS),
         NodeParameters(names.VIEW_NODE, view_node.PARAMETERS),
         NodeParameters(names.FLEET_NODE, fleet.PARAMETERS))
"""The nodes whose parameters the reference lists, in the order of the pages."""


def pages(root: Path = ROOT) -> dict[Path, str]:
    """Every generated page as it should read (relative path -> text)."""
    return reference_pages(root, NODES, GRAPH_TOPICS + OPERATION_TOPICS, type_name, qos)


def stale(wanted: dict[Path, str], root: Path = ROOT) -> list[Path]:
    """The pages of ``wanted`` (from :func:`pages`) whose file under ``root`` differs."""
    return [p for p, text in wanted.items() if (root / p).read_text(encoding='utf-8') != text]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='write nothing; exit 1 if a page is stale')
    args = parser.parse_args(argv)
    try:
        wanted = pages()
    except ValueError as exc:
        print(f'gen_reference.py: error: {exc}', file=sys.stderr)
        return 2
    old = stale(wanted)
    if args.check:
        for p in old:
            print(f'{p} is stale: run scripts/gen_reference.py', file=sys.stderr)
        return 1 if old else 0
    for p in old:
        (ROOT / p).write_text(wanted[p], encoding='utf-8')
        print(f'wrote {p}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
