"""Key-image switching rule of Section IV-A.

The desired key image I^ is reached "as soon as the image error e is below a threshold tau, and
starts to rise". We read it as: at step k, I^ is reached when the previous error e_{k-1} < tau and
e rises at step k (the minimum of e fell below tau). The next key image then becomes the target;
the error history restarts with it.

Without ``rising`` the raw rule e_k > e_{k-1} is used (the paper's). ``rising`` lets a rule judge
the rise otherwise (e.g. on the features matched at both steps,
:func:`vortexnav.core.matching.rises`). The rules a replay can use, with their memory, are in
:mod:`vortexnav.nav.switching`; :class:`KeySwitch` is the same state machine as one value.
"""

from __future__ import annotations

from dataclasses import dataclass


def key_reached(
    last_e_px: float | None, e_px: float, tau_px: float, rising: bool | None = None
) -> bool:
    """The paper's test: the previous error ``last_e_px`` was below ``tau_px`` [px] and the error
    rises now (``e_px > last_e_px``, or ``rising`` when it is given). False without a previous
    error (right after a switch, or after a step with nothing matched)."""
    if last_e_px is None or last_e_px >= tau_px:
        return False
    return e_px > last_e_px if rising is None else rising


@dataclass(frozen=True)
class KeySwitch:
    """State of the topological navigation: target key index and the last error seen for it.

    Attributes:
        index: index of the current desired key image, 0-based.
        n_keys: number of key images N.
        tau_px: threshold tau [px].
        last_e_px: error at the previous step for this target, None right after a switch.
        done: True once the last key image has been reached.
    """

    index: int
    n_keys: int
    tau_px: float
    last_e_px: float | None = None
    done: bool = False

    def reached(self, e_px: float, rising: bool | None = None) -> bool:
        """True when e_px marks the target as reached (e was below tau and starts to rise).
        ``rising``: whether e rises on the features matched at both steps (None: e_px > last)."""
        return key_reached(self.last_e_px, e_px, self.tau_px, rising)

    def advance(self) -> KeySwitch:
        """Make the next key image the target now (the opt-in fallback of a replay); on the
        last key image, mark the path done."""
        if self.done:
            return self
        if self.index + 1 >= self.n_keys:
            return KeySwitch(self.index, self.n_keys, self.tau_px, self.last_e_px, True)
        return KeySwitch(self.index + 1, self.n_keys, self.tau_px, None, False)

    def update(self, e_px: float | None, rising: bool | None = None) -> KeySwitch:
        """Feed this step's error (None when no feature is matched) and, optionally, whether it
        rises on a constant feature set; returns the next state."""
        if self.done:
            return self
        if e_px is None:
            return KeySwitch(self.index, self.n_keys, self.tau_px, None, False)
        if self.reached(e_px, rising):
            if self.index + 1 >= self.n_keys:
                return KeySwitch(self.index, self.n_keys, self.tau_px, e_px, True)
            return KeySwitch(self.index + 1, self.n_keys, self.tau_px, None, False)
        return KeySwitch(self.index, self.n_keys, self.tau_px, e_px, False)
