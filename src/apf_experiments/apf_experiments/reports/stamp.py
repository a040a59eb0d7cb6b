"""The stamp of a generated result: the code it was made with and the machine it ran on.

Every report under ``docs/results/`` says both in its header, so a figure read later can be set
against the commit and the hardware that produced it.
"""

from __future__ import annotations

from collections.abc import Sequence
import os
from pathlib import Path
import platform
import subprocess

CPUINFO = Path('/proc/cpuinfo')


def git_revision(root: Path, outputs: Sequence[Path]) -> str:
    """The commit checked out at ``root``, and whether tracked files other than ``outputs``
    (this report's own files, which a rerun replaces; those outside ``root`` are not tracked
    anyway) differ from it."""
    inside = [p.resolve() for p in outputs if p.resolve().is_relative_to(root.resolve())]
    excludes = [f':(exclude){os.path.relpath(p, root.resolve())}' for p in inside]
    try:
        rev = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=root, check=True,
                             capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no', '--',
                                '.', *excludes], cwd=root, check=True, capture_output=True,
                               text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return 'unknown (not a git checkout)'
    return f'`{rev}`' + (' with uncommitted changes' if dirty.strip() else '')


def cpu_model(cpuinfo: Path = CPUINFO) -> str:
    """The processor's model name (Linux ``/proc/cpuinfo``, else the platform's own word, else
    ``unknown CPU``)."""
    try:
        for line in cpuinfo.read_text(encoding='utf-8', errors='replace').splitlines():
            key, _, value = line.partition(':')
            if key.strip() == 'model name' and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or 'unknown CPU'


def machine_text(cpuinfo: Path = CPUINFO) -> str:
    """``AMD EPYC, 2 cores, Linux x86_64, CPython 3.11.7``: what a figure was measured on."""
    cores = os.cpu_count() or 1
    return (f'{cpu_model(cpuinfo)}, {cores} core{"s" if cores != 1 else ""}, '
            f'{platform.system()} {platform.machine()}, '
            f'{platform.python_implementation()} {platform.python_version()}')


def stamp_line(revision: str, cpuinfo: Path = CPUINFO) -> str:
    """The header line of a generated result: ``Code REVISION, measured on MACHINE.``"""
    return f'Code {revision}, measured on {machine_text(cpuinfo)}.'
