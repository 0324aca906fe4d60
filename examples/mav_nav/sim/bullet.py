"""pybullet, imported without the line its C extension writes to stderr on import.

That line ("pybullet build time: ...") would otherwise open the output of every ``python -m
mav_nav`` command and every log of a training run. Import ``p`` from here, not pybullet itself.
"""

from __future__ import annotations

import os
import sys


def _import_quietly():
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to silence
        import pybullet
        return pybullet
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 2)
            import pybullet
    finally:  # restored before an import error's traceback is printed
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


p = _import_quietly()
