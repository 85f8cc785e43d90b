"""Replay: closed-loop visual path following with vortex-field obstacle avoidance (Section IV).

Each 30 Hz step senses (image -> features matched with the current key image -> X, X^, e;
scan -> occupancy grid -> mu -> f -> alpha -> H), computes (v, omega, phi_dot) with law (13),
applies it in pybullet and logs every variable to MCAP. The desired key image switches when
e < tau and e starts to rise, until the last one is reached.

Stop reasons (``stop_reason`` in the metadata): ``completed`` (last key image reached),
``features_lost`` (no feature matched for longer than ``lost_timeout_s``), ``time_limit``, and
``collision`` only when ``stop_on_collision`` is set (a collision is otherwise just logged).
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vortexnav import __version__
from vortexnav.core.activation import activation
from vortexnav.core.grid import GridMemory, GridSpec, occupancy
from vortexnav.core.matching import image_error, matched_distances, rises
from vortexnav.core.switching import KeySwitch
from vortexnav.core.visual import closed_form_law
from vortexnav.core.vortex import heading_alpha, vortex_field
from vortexnav.errors import ConfigError, ParameterError
from vortexnav.params import Params
from vortexnav.teach import record_sensors, step_time_ns, world_sha256

log = logging.getLogger(__name__)

SWITCH_RULES = ("raw", "matched-set", "fallback")
FALLBACK_STEPS = 5  # steps in a row the next key image must look closer (fallback variant)


@dataclass(frozen=True)
class ReplayOptions:
    """How a replay runs.

    Attributes:
        params: controller parameters (the paper's by default).
        avoidance: False forces H = 0 (the controller of the authors' earlier work).
        seed: seeds the run's one random generator (pixel noise, when asked).
        pixel_noise_px: std of Gaussian noise added to feature pixel coordinates (0: ideal).
        max_time_s: time limit; None -> 2 x the teach duration + 10 s.
        lost_timeout_s: stop when no feature has matched for this long.
        stop_on_collision: stop at the first contact.
        switch_rule: how "e starts to rise" is judged for the key-image switch: "raw" (the
            paper's rule, the default: the mean e of each step as it is) or "matched-set"
            (an opt-in variant: on the features matched at both steps, so a feature entering
            or leaving the view does not fake a rise) or "fallback" (an opt-in variant: the
            paper's rule, plus a switch to the next key image once the image error with
            respect to it has been smaller than with respect to the current one for
            ``FALLBACK_STEPS`` steps in a row — for a robot that a detour left where e never
            falls below tau).
    """

    params: Params = field(default_factory=Params)
    avoidance: bool = True
    seed: int = 0
    pixel_noise_px: float = 0.0
    max_time_s: float | None = None
    lost_timeout_s: float = 1.0
    stop_on_collision: bool = False
    switch_rule: str = "raw"

    def __post_init__(self) -> None:
        if self.switch_rule not in SWITCH_RULES:
            raise ParameterError(
                f"switch_rule must be one of {', '.join(SWITCH_RULES)}, got {self.switch_rule!r}"
            )
        if not (math.isfinite(self.pixel_noise_px) and self.pixel_noise_px >= 0):
            raise ParameterError(f"pixel_noise_px must be >= 0, got {self.pixel_noise_px}")
        if self.max_time_s is not None and not (
            math.isfinite(self.max_time_s) and self.max_time_s > 0
        ):
            raise ParameterError(f"max_time_s must be > 0, got {self.max_time_s}")
        if not (math.isfinite(self.lost_timeout_s) and self.lost_timeout_s > 0):
            raise ParameterError(f"lost_timeout_s must be > 0, got {self.lost_timeout_s}")


@dataclass(frozen=True)
class ReplayResult:
    path: Path
    steps: int
    completed: bool
    stop_reason: str
    key_images_reached: int
    e_mean_px: float
    delta_cm: float
    collisions: int
    min_clearance_m: float
    timings_s: dict[str, float] = field(default_factory=dict)
    """Total wall-clock time per stage of the loop: render, features, scan, contact, grid,
    control, physics, logging."""


def _obstacle_boxes(obstacles):
    return [(o.name, o.center, o.size, o.yaw, o.color) for o in obstacles]


def replay(
    db_path: str | Path,
    scenario,
    out: str | Path,
    *,
    options: ReplayOptions | None = None,
    force: bool = False,
    progress: bool | None = None,
) -> ReplayResult:
    """Replay the database's visual path in a scenario and record it to ``out`` (MCAP).

    Args:
        db_path: key-image database folder (see :mod:`vortexnav.database`).
        scenario: a :class:`vortexnav.world.Scenario` or the path of a scenario TOML file.
        out: recording to write (temporary name, renamed when complete).
        options: see :class:`ReplayOptions`.
    """
    from vortexnav.database import load_database
    from vortexnav.io.writer import Recorder
    from vortexnav.sim import Simulator
    from vortexnav.sim.simulator import Frame
    from vortexnav.world import load_scenario

    options = options or ReplayOptions()
    p = options.params
    if not isinstance(scenario, str | Path):
        scn = scenario
    else:
        scn = load_scenario(scenario)
    db = load_database(db_path)
    if db.world_sha256 and db.world_sha256 != world_sha256(scn.world):
        raise ConfigError(
            f"{scn.source_path}: its world differs from the one the database {db_path} was "
            "taught in (world hash mismatch)"
        )
    rng = np.random.default_rng(options.seed)
    spec = GridSpec(p.cell_size, p.grid_lateral, p.grid_forward)
    memory = GridMemory(spec, p.K)
    switch = KeySwitch(0, db.n_keys, p.tau_px)
    dt = p.dt
    teach_s = db.keys[-1].t_ns / 1e9
    max_time = options.max_time_s if options.max_time_s is not None else 2 * teach_s + 10
    max_steps = int(max_time / dt)
    lost_steps_max = max(1, round(options.lost_timeout_s / dt))
    keys_ids = [k.ids for k in db.keys]
    v_int = 0.0
    prev_dists = None
    closer_steps = 0
    lost = 0
    stop_reason = "time_limit"
    e_sum, e_n, n_coll, min_clear = 0.0, 0, 0, math.inf
    steps = 0
    boxes = _obstacle_boxes(scn.obstacles)
    meta = {
        "stage": "replay",
        "version": __version__,
        **{k: repr(v) for k, v in p.to_dict().items()},
        "seed": str(options.seed),
        "avoidance": str(options.avoidance).lower(),
        "switch_rule": options.switch_rule,
        "pixel_noise_px": repr(options.pixel_noise_px),
        "scenario_name": scn.name,
        "scenario_file": str(scn.source_path),
        "scenario": scn.source_text,
        "world": scn.world.source_text,
        "world_sha256": world_sha256(scn.world),
        "db_path": str(db_path),
        "db_sha256": db.content_sha256,
        "db_source_sha256": db.source_sha256,
        "n_keys": str(db.n_keys),
    }
    x0, y0, th0 = db.keys[0].pose
    show = None if progress is None else not progress
    with (
        Simulator(scn.world, scn.obstacles) as sim,
        Recorder(out, force=force) as rec,
        tqdm(total=db.n_keys, disable=show, desc=f"replay {scn.name}", unit="key") as bar,
    ):
        sim.reset(x0, y0, th0, 0.0)
        clock = _StageClock()
        for step in range(max_steps):
            t_ns = step_time_ns(step)
            clock.start()
            rgb, seg = sim.capture()
            clock.lap("render")
            feats = sim.extract_features(seg)
            clock.lap("features")
            frame = Frame(rgb=rgb, features=feats, state=sim.state)
            scan = sim.scan()
            clock.lap("scan")
            contact = sim.contact()
            state = sim.state
            clock.lap("contact")
            record_sensors(rec, sim, t_ns, frame, scan)
            clock.lap("logging")
            key = db.keys[switch.index]
            uv = np.asarray(feats.uv, dtype=float)
            XY = np.asarray(feats.XY, dtype=float)
            if options.pixel_noise_px > 0 and len(uv):
                noise = rng.normal(0.0, options.pixel_noise_px, uv.shape)
                uv = uv + noise
                cam = scn.world.camera
                XY = XY + noise / np.array([cam.fx, cam.fy])
            m = image_error(feats.ids, uv, XY, keys_ids[switch.index], key.uv_px, key.XY)
            dists, rising = None, None
            if options.switch_rule == "matched-set":
                dists = matched_distances(feats.ids, uv, keys_ids[switch.index], key.uv_px)
                rising = rises(prev_dists, dists)
            fallback = False
            if options.switch_rule == "fallback" and switch.index + 1 < db.n_keys:
                nk = db.keys[switch.index + 1]
                m_next = image_error(feats.ids, uv, XY, nk.ids, nk.uv_px, nk.XY)
                closer = m.n_matched and m_next.n_matched and m_next.e_px < m.e_px
                closer_steps = closer_steps + 1 if closer else 0
                fallback = closer_steps >= FALLBACK_STEPS
            clock.lap("features")
            memory = memory.push(occupancy(spec, scan.points_robot))
            mu = memory.mu()
            f = vortex_field(spec, mu)
            alpha_field = heading_alpha(f)
            alpha = alpha_field if options.avoidance else 0.0
            H = activation(alpha, p.beta)
            clock.lap("grid")
            cmd = closed_form_law(m.X, m.X_hat, state.phi, alpha, v_int, p, H=H)
            clock.lap("control")
            applied = sim.step(cmd.v, cmd.omega, cmd.phi_dot, dt)
            clock.lap("physics")
            v_int += (p.v_hat - applied.v) * dt
            steps = step + 1
            next_switch = switch.update(m.e_px if m.n_matched else None, rising)
            if fallback and next_switch.index == switch.index and not next_switch.done:
                next_switch = switch.advance()
                log.info(
                    "key image %d skipped at step %d (fallback), e = %.2f px",
                    switch.index,
                    step,
                    m.e_px,
                )
            if next_switch.index != switch.index:
                closer_steps = 0
            switched = next_switch.index != switch.index or (next_switch.done and not switch.done)
            if switched:
                log.info("key image %d reached at step %d, e = %.2f px", switch.index, step, m.e_px)
                bar.update(1)
            rec.control(
                t_ns,
                {
                    "step": step,
                    "t": t_ns / 1e9,
                    "key_index": switch.index,
                    "X": m.X,
                    "X_hat": m.X_hat,
                    "e_px": m.e_px,
                    "n_matched": m.n_matched,
                    "phi": state.phi,
                    "phi_dot": cmd.phi_dot,
                    "v": cmd.v,
                    "v_hat": p.v_hat,
                    "omega": cmd.omega,
                    "alpha": alpha,
                    "alpha_field": alpha_field,
                    "H": H,
                    "x": state.x,
                    "y": state.y,
                    "theta": state.theta,
                    "collision": bool(contact.collision),
                    "min_clearance": float(min(contact.min_clearance, 1e3)),
                    "v_applied": applied.v,
                    "omega_applied": applied.omega,
                    "phi_dot_applied": applied.phi_dot,
                    "v_integral": v_int,
                    "switched": switched,
                    "fallback": fallback,
                },
            )
            rec.grid(t_ns, mu, cell_size=spec.cell_size, lateral=spec.lateral)
            rec.vortex(t_ns, f, alpha_field, H)
            if step % 30 == 0:
                rec.scene(t_ns, boxes)
            if switched or step % 30 == 0:
                rec.key_image(t_ns, db.key_image_bytes(next_switch.index))
            clock.lap("logging")
            if m.n_matched:
                e_sum += m.e_px
                e_n += 1
            n_coll += int(contact.collision)
            min_clear = min(min_clear, contact.min_clearance)
            prev_dists = None if next_switch.index != switch.index or not m.n_matched else dists
            switch = next_switch
            if switch.done:
                stop_reason = "completed"
                break
            lost = lost + 1 if m.n_matched == 0 else 0
            if lost >= lost_steps_max:
                stop_reason = "features_lost"
                break
            if contact.collision and options.stop_on_collision:
                stop_reason = "collision"
                break
        final = state  # the last logged pose: the one evaluate measures Delta from
        kx, ky, _ = db.keys[-1].pose
        delta_cm = 100.0 * math.hypot(final.x - kx, final.y - ky)
        reached = db.n_keys if switch.done else switch.index
        meta.update(
            {
                "completed": str(switch.done).lower(),
                "stop_reason": stop_reason,
                "steps": str(steps),
                "key_images_reached": str(reached),
                "params_json": json.dumps(p.to_dict(), sort_keys=True),
            }
        )
        rec.metadata("vortexnav", meta)
    e_mean = e_sum / e_n if e_n else math.nan
    log.info(
        "replay %s: %s after %d steps, e_mean %.1f px, delta %.0f cm, %d collision steps",
        scn.name,
        stop_reason,
        steps,
        e_mean,
        delta_cm,
        n_coll,
    )
    return ReplayResult(
        Path(out),
        steps,
        switch.done,
        stop_reason,
        reached,
        e_mean,
        delta_cm,
        n_coll,
        min_clear,
        dict(clock.totals),
    )


class _StageClock:
    """Accumulates wall-clock time per named stage of a loop (for the benchmark)."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}
        self._t = time.perf_counter()

    def start(self) -> None:
        self._t = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.totals[stage] = self.totals.get(stage, 0.0) + now - self._t
        self._t = now
