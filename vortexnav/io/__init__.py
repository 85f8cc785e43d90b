"""Recording layer: MCAP writer, message builders and reader (no simulator, numpy in and out).

- :class:`Recorder` writes a recording atomically (temporary file, renamed when finished).
- :class:`Recording` reads one back, turning every failure into a ``RecordingError``.
- :func:`atomic_output` / :func:`atomic_output_dir`: the same all-or-nothing rule for any output.
- :mod:`vortexnav.io.messages`: the pure message builders, the topic table and the /control
  field names of DESIGN.md.
"""

from vortexnav.io.atomic import atomic_output, atomic_output_dir
from vortexnav.io.messages import (
    CONTROL_FIELDS,
    REPLAY_TOPICS,
    TEACH_TOPICS,
    decode_grid,
    grid_cell_to_base_link,
)
from vortexnav.io.reader import Recording, decode_jpeg, file_sha256
from vortexnav.io.writer import Recorder

__all__ = [
    "CONTROL_FIELDS",
    "REPLAY_TOPICS",
    "TEACH_TOPICS",
    "Recorder",
    "Recording",
    "atomic_output",
    "atomic_output_dir",
    "decode_grid",
    "decode_jpeg",
    "file_sha256",
    "grid_cell_to_base_link",
]
