"""Key-image switching rules: when is the desired key image reached?

A rule implements :class:`SwitchRule`. Each step the navigator calls ``update(step)`` with the
matches against the current key image (and a way to match the next one); the rule answers with a
:class:`Decision`. The navigator owns the key index and calls ``reset()`` whenever it changes, so
a rule forgets what it remembered about the previous key image. Every rule owns its memory.

:data:`SWITCH_RULES` is the one registry of rules: the sweep files' ``switch_rules`` and the
docs come from it; their names and summaries, the CLI's choices, are
:data:`vortexnav.nav.choices.SWITCH_RULE_SUMMARIES` (plain data, for a cheap ``--help``).
``"raw"`` is the paper's rule and the default.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, NamedTuple, Protocol, runtime_checkable

from vortexnav.core.matching import (
    ImageError,
    image_expansion,
    median_change,
    median_distance,
    rises,
)
from vortexnav.core.switching import key_reached
from vortexnav.nav.choices import SWITCH_RULE_SUMMARIES
from vortexnav.nav.types import Matches

FALLBACK_STEPS = 5  # steps in a row the next key image must look closer (fallback variant)
# relocalise variant (RelocaliseRule)
RELOC_STUCK_S = 1.0  # e above tau this long in a row -> relocalise
RELOC_FALLING = 0.5  # n_matched below this fraction of its peak on the key image -> relocalise
RELOC_WINDOW = (-1, 3)  # the key images tried: i - 1 ... i + 3
RELOC_MARGIN = 0.8  # a neighbour must have e below this fraction of the current e ...
RELOC_STEPS = 3  # ... and be the same best neighbour this many steps in a row (hysteresis)
RELOC_MIN_MATCHED = 8  # a neighbour with fewer matched points is not a candidate
RELOC_PASSED = 1.5  # e risen to this times its minimum (that minimum below 2 tau): key passed
# robust variant (RobustRule); benchmarks/switch_signal.py measured them (textured world, ORB)
ROBUST_RISE_PX = 1.2  # rise above the minimum that counts: 2 sigma of the step noise (0.57 px)
ROBUST_SCALE_STEPS = 3  # the pose test: the median of this many steps' image expansion ...
ROBUST_SCALE_MAX = 0.0  # ... at most this (log scale): the robot is at the key pose or past it
ROBUST_PASSED_PX = 5.0  # the last key: a rise this large means passed, whatever the expansion
ROBUST_POSE_TAU = 1.5  # the pose test counts once e_r was below this many tau (beside the path)
ROBUST_MIN_MATCHED = 8  # a step with fewer matched points holds e_r and the expansion
ROBUST_PULL = 0.1  # each step e_r moves this fraction of the way to the median distance


@dataclass(frozen=True)
class SwitchStep:
    """What a rule sees at one step.

    Attributes:
        matches: the pairs matched with the current key image; error: their X, X^, e, n.
        has_next: the current key image is not the last one.
        error_next: computes the error with respect to the next key image (only when
            ``has_next``; call it only if the rule needs it: it runs the front-end again).
        error_at: the error with respect to the key image ``offset`` away from the current one
            (None outside the database); runs the front-end again, like ``error_next``.
        dt: the control period [s].
    """

    matches: Matches
    error: ImageError
    has_next: bool
    error_next: Callable[[], ImageError]
    error_at: Callable[[int], ImageError | None] | None = None
    dt: float = 1.0 / 30.0


class Decision(NamedTuple):
    """reached: the key image is reached by the rule's test; fallback: the rule's fallback
    condition holds (skip to the next key image even if not reached); jump: with fallback, go
    to the key image this many away instead of the next one (relocalisation; may be <= 0)."""

    reached: bool
    fallback: bool = False
    jump: int | None = None


@runtime_checkable
class SwitchRule(Protocol):
    name: ClassVar[str]
    summary: ClassVar[str]

    def update(self, step: SwitchStep) -> Decision: ...

    def reset(self) -> None: ...


class RawRule:
    """The paper's rule: the previous error e was below tau and e rises (e_k > e_{k-1}, on the
    mean error of each step as it is)."""

    name = "raw"
    summary = SWITCH_RULE_SUMMARIES["raw"]

    def __init__(self, tau_px: float) -> None:
        self.tau_px = tau_px
        self._last_e: float | None = None

    def reset(self) -> None:
        self._last_e = None

    def _reached(self, error: ImageError, rising: bool | None = None) -> bool:
        if not error.n_matched:
            self._last_e = None
            return False
        reached = key_reached(self._last_e, error.e_px, self.tau_px, rising)
        self._last_e = error.e_px
        return reached

    def update(self, step: SwitchStep) -> Decision:
        return Decision(self._reached(step.error))


class MatchedSetRule(RawRule):
    """Opt-in variant: "e rises" is judged on the features matched at both steps, so a feature
    entering or leaving the view does not fake a rise."""

    name = "matched-set"
    summary = SWITCH_RULE_SUMMARIES["matched-set"]

    def __init__(self, tau_px: float) -> None:
        super().__init__(tau_px)
        self._prev: tuple | None = None

    def reset(self) -> None:
        super().reset()
        self._prev = None

    def update(self, step: SwitchStep) -> Decision:
        dists = step.matches.distances()
        reached = self._reached(step.error, rises(self._prev, dists))
        self._prev = dists if step.error.n_matched else None
        return Decision(reached)


class FallbackRule(RawRule):
    """Opt-in variant: the paper's rule, plus a skip to the next key image once the error with
    respect to it has been smaller than with respect to the current one for
    ``FALLBACK_STEPS`` steps in a row (for a robot that a detour left where e never falls
    below tau)."""

    name = "fallback"
    summary = SWITCH_RULE_SUMMARIES["fallback"]

    def __init__(self, tau_px: float, steps: int = FALLBACK_STEPS) -> None:
        super().__init__(tau_px)
        self.steps = steps
        self._closer = 0

    def reset(self) -> None:
        super().reset()
        self._closer = 0

    def update(self, step: SwitchStep) -> Decision:
        fallback = False
        if step.has_next:
            m, m_next = step.error, step.error_next()
            closer = m.n_matched and m_next.n_matched and m_next.e_px < m.e_px
            self._closer = self._closer + 1 if closer else 0
            fallback = self._closer >= self.steps
        return Decision(self._reached(step.error), fallback)


class MedianRule(RawRule):
    """Opt-in variant for noisy (image) matches: the paper's test on a short running median of
    e, the median of the last ``MEDIAN_STEPS`` steps' errors since the key image became the
    target ("e < tau and e starts to rise" read on the median, so one step whose inlier set
    happens to give a larger e does not count as a rise). No decision before ``MEDIAN_STEPS``
    matched steps; a step with nothing matched starts the window again."""

    name = "median"
    summary = SWITCH_RULE_SUMMARIES["median"]
    MEDIAN_STEPS = 3

    def __init__(self, tau_px: float) -> None:
        super().__init__(tau_px)
        self._window: list[float] = []

    def reset(self) -> None:
        super().reset()
        self._window = []

    def update(self, step: SwitchStep) -> Decision:
        if not step.error.n_matched:
            self._window = []
            self._last_e = None
            return Decision(False)
        self._window = [*self._window, step.error.e_px][-self.MEDIAN_STEPS :]
        if len(self._window) < self.MEDIAN_STEPS:
            return Decision(False)
        median = sorted(self._window)[self.MEDIAN_STEPS // 2]
        reached = key_reached(self._last_e, median, self.tau_px)
        self._last_e = median
        return Decision(reached)


class RelocaliseRule(RawRule):
    """Opt-in variant: key-image relocalisation, which generalises ``fallback``.

    The paper's rule, plus: when e has stayed above tau for ``stuck_s`` seconds, or the number
    of matched points has fallen below ``falling`` times its peak on the current key image (the
    features are about to be lost), match the neighbouring key images i + ``window[0]`` ...
    i + ``window[1]`` and jump to the one with the smallest e, if it has at least
    ``min_matched`` points, an e below ``margin`` times the current e, and stays the best for
    ``steps`` steps in a row (hysteresis). When no neighbour is better but e has risen to
    ``passed`` times the smallest e seen on the current key image, and that smallest e was
    below 2 tau, the key image was passed without e ever falling below tau: the rule then
    moves on to the next one (with the same hysteresis). As in the localisation against
    neighbouring key frames of VT&R (Furgale & Barfoot, J. Field Robotics 2010), Bearnav
    (Krajnik et al., 2017) and the visual memory of Royer et al. (IJCV 2007) / Courbon et al.
    (2009).
    """

    name = "relocalise"
    summary = SWITCH_RULE_SUMMARIES["relocalise"]

    def __init__(
        self,
        tau_px: float,
        *,
        stuck_s: float = RELOC_STUCK_S,
        falling: float = RELOC_FALLING,
        window: tuple[int, int] = RELOC_WINDOW,
        margin: float = RELOC_MARGIN,
        steps: int = RELOC_STEPS,
        min_matched: int = RELOC_MIN_MATCHED,
        passed: float = RELOC_PASSED,
    ) -> None:
        super().__init__(tau_px)
        self.stuck_s, self.falling, self.window = stuck_s, falling, window
        self.margin, self.steps, self.min_matched = margin, steps, min_matched
        self.passed = passed
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._above_s = 0.0
        self._peak = 0
        self._e_min = float("inf")
        self._best: int | None = None
        self._best_count = 0

    def _lost_way(self, error: ImageError, dt: float) -> bool:
        self._above_s = self._above_s + dt if error.e_px > self.tau_px else 0.0
        self._peak = max(self._peak, error.n_matched)
        if error.n_matched:
            self._e_min = min(self._e_min, error.e_px)
        falling = error.n_matched < self.falling * self._peak
        return self._above_s >= self.stuck_s - 1e-9 or falling  # 1e-9: sums of dt

    def update(self, step: SwitchStep) -> Decision:
        error = step.error
        reached = self._reached(error)
        if reached or step.error_at is None or not self._lost_way(error, step.dt):
            self._best, self._best_count = None, 0
            return Decision(reached)
        best, best_e = None, self.margin * error.e_px if error.n_matched else float("inf")
        for k in range(self.window[0], self.window[1] + 1):
            if k == 0:
                continue
            e = step.error_at(k)
            if e is not None and e.n_matched >= self.min_matched and e.e_px < best_e:
                best, best_e = k, e.e_px
        if best is None and step.has_next and error.n_matched:
            if self._e_min < 2 * self.tau_px and error.e_px >= self.passed * self._e_min:
                best = 1  # passed: on to the next key image
        if best is not None and best == self._best:
            self._best_count += 1
        else:
            self._best, self._best_count = best, int(best is not None)
        if best is not None and self._best_count >= self.steps:
            return Decision(False, True, best)
        return Decision(False)


class RobustRule(RawRule):
    """Opt-in variant for image matches with outliers: the paper's test read on a robust image
    error, and a key image also reached where the image says the robot is at its pose.

    The error the rule reads, e_r [px], starts at the median distance of the matched pairs on
    the first step of a key image with at least ``min_matched`` points, then moves step by step
    by the median change of the distance of the features matched at both steps
    (:func:`median_change`): neither a feature entering or leaving the matched set nor a gross
    outlier moves it. Each step it is also pulled ``pull`` of the way to the step's median
    distance (the sum of the changes would otherwise drift as a random walk). A step with fewer
    than ``min_matched`` points holds e_r. The rise: the smallest e_r was below tau and e_r
    has risen ``rise_px`` above it (a rise with hysteresis, about 2 sigma of e_r's detrended
    step noise: a fake rise of a few tenths of a pixel on a falling trend does not count).

    The pose: the image expansion of the matched pairs (:func:`image_expansion`, the log of how
    much larger the scene looks in the key image than in the current one; positive while the
    key pose is still ahead, about 0 at it), as the median of its last ``scale_steps`` values,
    is at most ``scale_max``, once the smallest e_r was below ``pose_tau`` times tau (a robot
    beside the taught path may never see e below tau). A key image is reached by the rise or at
    the pose; the last one, where Δ is measured, at the pose or after a rise of ``passed_px``
    (clearly passed): beside the taught path e can still fall past the key pose. Measurements
    behind the constants: ``benchmarks/switch_signal.py`` (docs: variants).
    """

    name = "robust"
    summary = SWITCH_RULE_SUMMARIES["robust"]

    def __init__(
        self,
        tau_px: float,
        *,
        rise_px: float = ROBUST_RISE_PX,
        scale_steps: int = ROBUST_SCALE_STEPS,
        scale_max: float = ROBUST_SCALE_MAX,
        passed_px: float = ROBUST_PASSED_PX,
        pose_tau: float = ROBUST_POSE_TAU,
        min_matched: int = ROBUST_MIN_MATCHED,
        pull: float = ROBUST_PULL,
    ) -> None:
        super().__init__(tau_px)
        self.rise_px, self.scale_steps = rise_px, scale_steps
        self.scale_max, self.passed_px = scale_max, passed_px
        self.pose_tau, self.min_matched, self.pull = pose_tau, min_matched, pull
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.e_r: float | None = None  # the robust error [px]
        self.e_min = float("inf")
        self._prev: tuple | None = None
        self._scales: list[float] = []

    def _robust_error(self, step: SwitchStep) -> float | None:
        """This step's e_r (None before the first matched step of the key image)."""
        if step.error.n_matched < self.min_matched:
            return self.e_r
        dists = step.matches.distances()
        level = median_distance(step.matches.uv_px, step.matches.key_uv_px)
        if self.e_r is None:
            self.e_r = level
        else:
            change = median_change(self._prev, dists)
            e_r = self.e_r + (change if change is not None else 0.0)
            self.e_r = e_r + self.pull * (level - e_r)  # bounds the drift of the summed changes
        self._prev = dists
        scale = image_expansion(step.matches.uv_px, step.matches.key_uv_px)
        if scale is not None:
            self._scales = [*self._scales, scale][-self.scale_steps :]
        return self.e_r

    def at_pose(self) -> bool:
        """The median image expansion of the last steps says the key pose is reached."""
        if len(self._scales) < self.scale_steps:
            return False
        return float(sorted(self._scales)[self.scale_steps // 2]) <= self.scale_max

    def update(self, step: SwitchStep) -> Decision:
        e_r = self._robust_error(step)
        if e_r is None:
            return Decision(False)
        self.e_min = min(self.e_min, e_r)
        at_pose = self.e_min < self.pose_tau * self.tau_px and self.at_pose()
        if self.e_min >= self.tau_px:
            return Decision(at_pose)
        rise = e_r - self.e_min
        return Decision(at_pose or rise > (self.rise_px if step.has_next else self.passed_px))


#: every switching rule by name; "raw" (the paper's) first
SWITCH_RULES: dict[str, type[RawRule]] = {
    rule.name: rule
    for rule in (RawRule, MatchedSetRule, FallbackRule, MedianRule, RelocaliseRule, RobustRule)
}


def make_switch_rule(name: str, tau_px: float) -> RawRule:
    """The rule called ``name`` with threshold ``tau_px``; ValueError for an unknown name."""
    try:
        return SWITCH_RULES[name](tau_px)
    except KeyError:
        raise ValueError(
            f"switch_rule must be one of {', '.join(SWITCH_RULES)}, got {name!r}"
        ) from None
