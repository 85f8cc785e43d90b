"""Key-image switching rule of Section IV-A.

The desired key image I^ is reached "as soon as the image error e is below a threshold tau, and
starts to rise". We read it as: at step k, I^ is reached when the previous error e_{k-1} < tau and
e_k > e_{k-1} (the minimum of e fell below tau and e now rises). The next key image then becomes
the target; the error history restarts with it.
"""

from __future__ import annotations

from dataclasses import dataclass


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

    def reached(self, e_px: float) -> bool:
        """True when e_px marks the target as reached (e was below tau and starts to rise)."""
        return self.last_e_px is not None and self.last_e_px < self.tau_px and e_px > self.last_e_px

    def update(self, e_px: float | None) -> KeySwitch:
        """Feed this step's error (None when no feature is matched); returns the next state."""
        if self.done:
            return self
        if e_px is None:
            return KeySwitch(self.index, self.n_keys, self.tau_px, None, False)
        if self.reached(e_px):
            if self.index + 1 >= self.n_keys:
                return KeySwitch(self.index, self.n_keys, self.tau_px, e_px, True)
            return KeySwitch(self.index + 1, self.n_keys, self.tau_px, None, False)
        return KeySwitch(self.index, self.n_keys, self.tau_px, e_px, False)
