"""The shipped worlds, scenarios and Foxglove layout, installed as ``vortexnav.datasets``.

This folder holds data only; reach its files through :mod:`vortexnav.resources`
(``importlib.resources``), never through a path relative to the current folder.
"""
