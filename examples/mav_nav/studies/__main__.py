"""``python -m mav_nav.studies <name> [args]``: run one study by its module name."""

from __future__ import annotations

import pkgutil
import runpy
import sys

import mav_nav.studies

NOT_STUDIES = {"common", "failures"}  # shared helpers, imported by the studies
STUDIES = sorted(m.name for m in pkgutil.iter_modules(mav_nav.studies.__path__)
                 if m.name not in NOT_STUDIES and not m.name.startswith("_"))


def main(argv: list[str]) -> None:
    """Run the study ``argv[0]`` as if it were ``__main__``, with ``argv[1:]`` as its arguments."""
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in STUDIES:
        given = f"unknown study {argv[0]!r}; " if argv and argv[0] not in ("-h", "--help") else ""
        raise SystemExit(f"{given}usage: python -m mav_nav.studies NAME [args], NAME one of: {', '.join(STUDIES)}")
    sys.argv = [f"python -m mav_nav.studies {argv[0]}", *argv[1:]]  # what its usage line names
    runpy.run_module(f"mav_nav.studies.{argv[0]}", run_name="__main__")


if __name__ == "__main__":
    main(sys.argv[1:])
