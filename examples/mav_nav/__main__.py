"""``python -m mav_nav``: see :mod:`mav_nav.cli`."""

from mav_nav.cli import main

main()
