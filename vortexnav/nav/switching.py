"""Key-image switching rules: when is the desired key image reached?

A rule implements :class:`SwitchRule`. Each step the navigator calls ``update(step)`` with the
matches against the current key image (and a way to match the next one); the rule answers with a
:class:`Decision`. The navigator owns the key index and calls ``reset()`` whenever it changes, so
a rule forgets what it remembered about the previous key image. Every rule owns its memory.

:data:`SWITCH_RULES` is the one registry of rule names: the CLI's choices, the sweep files'
``switch_rules`` and the docs come from it. ``"raw"`` is the paper's rule and the default.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, NamedTuple, Protocol, runtime_checkable

from vortexnav.core.matching import ImageError, rises
from vortexnav.core.switching import key_reached
from vortexnav.nav.types import Matches

FALLBACK_STEPS = 5  # steps in a row the next key image must look closer (fallback variant)


@dataclass(frozen=True)
class SwitchStep:
    """What a rule sees at one step.

    Attributes:
        matches: the pairs matched with the current key image; error: their X, X^, e, n.
        has_next: the current key image is not the last one.
        error_next: computes the error with respect to the next key image (only when
            ``has_next``; call it only if the rule needs it: it runs the front-end again).
    """

    matches: Matches
    error: ImageError
    has_next: bool
    error_next: Callable[[], ImageError]


class Decision(NamedTuple):
    """reached: the key image is reached by the rule's test; fallback: the rule's fallback
    condition holds (skip to the next key image even if not reached)."""

    reached: bool
    fallback: bool = False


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
    summary = "the paper: e < tau and the mean e rises"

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
    summary = "e rises on the features matched at both steps"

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
    summary = f"the paper's, plus a skip once the next key looks closer {FALLBACK_STEPS} steps"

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
    summary = "the paper's test on the median of the last 3 steps' e (noisy image matches)"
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


#: every switching rule by name; "raw" (the paper's) first
SWITCH_RULES: dict[str, type[RawRule]] = {
    rule.name: rule for rule in (RawRule, MatchedSetRule, FallbackRule, MedianRule)
}


def make_switch_rule(name: str, tau_px: float) -> RawRule:
    """The rule called ``name`` with threshold ``tau_px``; ValueError for an unknown name."""
    try:
        return SWITCH_RULES[name](tau_px)
    except KeyError:
        raise ValueError(
            f"switch_rule must be one of {', '.join(SWITCH_RULES)}, got {name!r}"
        ) from None
