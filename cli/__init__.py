"""The ``vortexnav`` command-line application (installed as ``vortexnav.cli``).

The CLI only parses arguments and delegates to library functions; every stage can be called
from Python without it.
"""
