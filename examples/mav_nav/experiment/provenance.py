"""Which code trained a run: spikerl's version and, in a git checkout, the commit and whether a
tracked Python source differed from it.

A run records this each time it starts or resumes (``progress.json``'s ``code``), so that runs of
different code are never averaged unknowingly: two rows are comparable only if their code is,
and a run resumed across a change of code says so.
"""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Optional

import spikerl

_HERE = Path(__file__).resolve().parent


def _git(*args: str) -> Optional[str]:
    """``git args`` run in this file's checkout, its output stripped; None outside a checkout or
    without git (an installed wheel has neither, and the run is then known by version alone)."""
    try:
        done = subprocess.run(["git", "-C", str(_HERE), *args], capture_output=True, text=True, timeout=30, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip()


def code_version() -> dict:
    """``{"spikerl": version, "commit": sha or None, "dirty": bool or None}``: ``dirty`` is whether
    a tracked Python source differed from the commit (results, figures and run directories do not
    count, and the spec records every setting a preset gave); both are None where the code is not
    a git checkout."""
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no", "--", "*.py") if commit else None
    return {"spikerl": spikerl.__version__, "commit": commit or None, "dirty": None if status is None else bool(status)}
