"""pybullet, imported without its banner.

The pybullet C extension writes ``pybullet build time: …`` to file descriptor 2 when it is first
imported. The CLI's contract is one ``Error: …`` line on stderr for bad input, so that banner is
sent to the null device while the module loads; an import error still propagates.
"""

from __future__ import annotations

import importlib
import os
import sys
from types import ModuleType


def import_pybullet() -> ModuleType:
    """Return the ``pybullet`` module, loading it with file descriptor 2 silenced."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no usable descriptor 2 (a detached process): nothing to silence
        return importlib.import_module("pybullet")
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            return importlib.import_module("pybullet")
    finally:
        os.dup2(saved, 2)
        os.close(saved)
