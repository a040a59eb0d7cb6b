"""``scripts/launch.py``'s ``main()`` in the test's process, for the refusals that happen before
a graph starts: the exit code and the message are the program's, without a subprocess's
start-up. A refusal that stopped refusing fails the test instead of starting a graph."""

from __future__ import annotations

import contextlib
import importlib.util
import io
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'


def refused_launch(monkeypatch: pytest.MonkeyPatch, *flags: str) -> tuple[int, str]:
    """``launch.py FLAGS`` in process: its exit code (argparse's ``SystemExit`` included) and
    what it wrote to stderr. Fails if it got as far as starting the graph."""
    from apf_experiments.graph.launcher import Launcher

    # By its path: ``launch`` is also the name of ROS 2's launch package.
    spec = importlib.util.spec_from_file_location('apf_launch_script', SCRIPTS / 'launch.py')
    assert spec is not None and spec.loader is not None
    launch = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch)

    def run(self: Launcher) -> int:
        raise AssertionError(f'launch.py {" ".join(flags)} was not refused: it started the graph')

    monkeypatch.setattr(Launcher, 'run', run)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            code = launch.main(list(flags))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return code, err.getvalue()
