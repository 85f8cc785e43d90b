"""The shipped sweep specifications, installed as ``vortexnav.sweeps``.

Their relative paths (``../datasets/...``) resolve the same way in a checkout and in an
installed wheel, where ``vortexnav/sweeps`` sits beside ``vortexnav/datasets``. Reach them
through :mod:`vortexnav.resources`.
"""
