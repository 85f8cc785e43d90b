"""Recording layer: MCAP writer, message builders and reader (no simulator, numpy in and out).

- :class:`Recorder` writes a recording atomically (temporary file, renamed when finished).
- :class:`Recording` reads one back, turning every failure into a ``RecordingError``.
- :func:`atomic_output` / :func:`atomic_output_dir`: the same all-or-nothing rule for any output.
- :mod:`vortexnav.io.messages`: the pure message builders, the topic table and the /control
  field names of DESIGN.md.

The names below are imported on first use, so ``import vortexnav.io.topics`` (the topic table)
loads neither the MCAP library, the protobuf schemas, OpenCV nor pandas.
"""

from vortexnav.lazy import lazy_exports

_WHERE = {
    "atomic": ("atomic_output", "atomic_output_dir"),
    "messages": (
        "CONTROL_FIELDS",
        "REPLAY_TOPICS",
        "TEACH_TOPICS",
        "decode_grid",
        "grid_cell_to_base_link",
    ),
    "images": ("decode_jpeg",),
    "reader": ("Recording", "file_sha256"),
    "writer": ("Recorder",),
}
__all__, __getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
