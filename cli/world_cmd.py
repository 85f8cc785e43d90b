"""``vortexnav show-world``: a top-view picture of a world or scenario, and optionally one camera
frame rendered on the taught path."""

from __future__ import annotations

import math
import os
from pathlib import Path

import click

from vortexnav.errors import ConfigError, VortexnavError


class OutputError(VortexnavError, OSError):
    """An output picture cannot be written."""


def _tmp_beside(path: Path) -> Path:
    """A temporary name in the same folder with the same suffix (written, then renamed, so no
    half-written picture is ever left under the final name)."""
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


def _check_out(path: str) -> Path:
    out = Path(path)
    if out.suffix.lower() not in (".png", ".jpg", ".jpeg", ".pdf", ".svg"):
        raise ConfigError(f"{path}: output must end in .png, .jpg, .pdf or .svg")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"{path}: cannot create its folder ({err.strerror})") from None
    return out


@click.command("show-world")
@click.option(
    "--scenario",
    "scenario_path",
    default="datasets/scenarios/A.toml",
    show_default=True,
    help="A scenario TOML file, or a world TOML file (no obstacles); datasets/... names the "
    "shipped files when no such file is here.",
)
@click.option("--out", "out", default="world.png", show_default=True, help="Top-view picture.")
@click.option("--frame", "frame_out", default=None, help="Also write the camera frame here.")
@click.option(
    "--at",
    "at_s",
    type=float,
    default=0.0,
    show_default=True,
    help="Arc length on the taught path [m] of the robot for --frame.",
)
def show_world(scenario_path: str, out: str, frame_out: str | None, at_s: float) -> None:
    """Draw the taught path, features and obstacles from above (and one camera frame)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vortexnav.plots.world import plot_topview
    from vortexnav.resources import resolve
    from vortexnav.world import load_world_or_scenario

    if not math.isfinite(at_s):
        raise ConfigError(f"--at: must be finite, got {at_s}")
    sc = load_world_or_scenario(resolve(scenario_path))
    out_path = _check_out(out)
    frame_path = None
    if frame_out:
        frame_path = Path(frame_out)
        if frame_path.suffix.lower() not in (".png", ".jpg", ".jpeg"):
            raise ConfigError(f"{frame_out}: --frame must end in .png or .jpg")
    pose = sc.world.path.pose_at(at_s) if frame_out else None
    fig, ax = plt.subplots(figsize=(9, 7), dpi=120)
    try:
        plot_topview(
            ax,
            sc.world,
            sc.obstacles,
            robot_pose=pose,
            title=f"{sc.name}: {Path(scenario_path).name} "
            f"(path {sc.world.path.length:.1f} m, {sc.world.n_features} features)",
        )
        fig.tight_layout()
        tmp = _tmp_beside(out_path)
        try:
            fig.savefig(tmp)
            os.replace(tmp, out_path)
        except OSError as err:
            tmp.unlink(missing_ok=True)
            raise OutputError(f"{out}: cannot write ({err.strerror})") from None
    finally:
        plt.close(fig)
    click.echo(f"wrote {out_path}")
    if frame_path is not None:
        import cv2

        from vortexnav.sim.simulator import Simulator

        with Simulator(sc.world, sc.obstacles) as sim:
            sim.reset_on_path(at_s)
            frame = sim.render()
        _check_out(str(frame_path))
        tmp = _tmp_beside(frame_path)
        if not cv2.imwrite(str(tmp), frame.rgb[:, :, ::-1]):
            tmp.unlink(missing_ok=True)
            raise OutputError(f"{frame_out}: cannot write the frame")
        os.replace(tmp, frame_path)
        click.echo(f"wrote {frame_path} (s = {at_s:g} m, {len(frame.features)} features visible)")


COMMANDS = [show_world]
