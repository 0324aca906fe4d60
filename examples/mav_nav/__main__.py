"""``python -m mav_nav``: see :mod:`mav_nav.experiment.cli`."""

from mav_nav.experiment.cli import main

main()
