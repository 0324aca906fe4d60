"""Which code trained a run: spikerl's version, the revision of its training code and, in a git
checkout, the commit and whether a tracked Python source differed from it.

A run records this each time it starts or resumes (``progress.json``'s ``code``), so that runs of
different code are never averaged unknowingly: two rows are comparable only if their code is,
and a run resumed across a change of code says so. Commits change with every edit of the
documentation; what decides whether two runs' numbers are comparable is the training code's
revision (:data:`TRAINING_CODE`), and the digest groups runs by it (:func:`training_code`).
"""

from __future__ import annotations

import subprocess
from importlib import metadata
from pathlib import Path
from typing import Optional, Sequence

import spikerl

_HERE = Path(__file__).resolve().parent

# The revision of the code that makes a run's numbers (the agents and their update, the networks,
# the coding, the env, its sensor and reward): the date from which it has been as it is. Give it
# the day's date in the change that alters what a seeded run computes, down to its rounding (a
# refactor that keeps every bit does not); runs of two revisions are never averaged.
TRAINING_CODE = "2026-12-18"
# Records made before they named the revision: every one of them ran the code of 2026-12-18
# (commits 9cbd018 on), the revision current when runs began to record their code.
FIRST_RECORDED_REVISION = "2026-12-18"
# The libraries whose versions change what a run computes (the physics, the networks' kernels,
# the SB3 baseline's learner): recorded beside the code, since a pin can be lifted.
LIBRARIES = ("torch", "numpy", "pybullet", "stable-baselines3")


def _git(*args: str) -> Optional[str]:
    """``git args`` run in this file's checkout, its output stripped; None outside a checkout or
    without git (an installed wheel has neither, and the run is then known by version alone)."""
    try:
        done = subprocess.run(["git", "-C", str(_HERE), *args], capture_output=True, text=True, timeout=30, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip()


def code_version() -> dict:
    """``{"spikerl": version, "training_code": TRAINING_CODE, "commit": sha or None, "dirty": bool
    or None, "libraries": {name: version}}``: ``dirty`` is whether a tracked Python source differed
    from the commit (results, figures and run directories do not count, and the spec records every
    setting a preset gave), both None where the code is not a git checkout; ``libraries`` are the
    versions of those that compute a run's numbers beside spikerl (None: not installed)."""
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no", "--", "*.py") if commit else None
    return {"spikerl": spikerl.__version__, "training_code": TRAINING_CODE, "commit": commit or None,
            "dirty": None if status is None else bool(status),
            "libraries": {name: _installed_version(name) for name in LIBRARIES}}


def _installed_version(distribution: str) -> Optional[str]:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def training_code(records: Sequence[dict]) -> Optional[str]:
    """The revision of the training code a run's ``records`` (its ``code``, one per start and
    resume) name: None for a run trained before runs recorded their code, the revisions joined by
    " → " in order for a run resumed across a change of them."""
    if not records:
        return None
    revisions = [record.get("training_code", FIRST_RECORDED_REVISION) for record in records]
    return " → ".join(r for i, r in enumerate(revisions) if i == 0 or r != revisions[i - 1])
