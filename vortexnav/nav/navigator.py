"""The navigator: one control step of visual path following with obstacle avoidance (Section IV).

:meth:`Navigator.step` takes an :class:`~vortexnav.nav.types.Observation` and returns a
:class:`~vortexnav.nav.types.NavOutput`: it matches the observation with the current key image
(the front-end), measures X, X^ and e, asks the switching rule whether the key image is reached,
updates the avoidance (alpha, H) from the scan and computes (v, omega, phi_dot) with law (13).
It owns the key-image index and the integral of (v_hat - v) dt; it touches no simulator and no
file, so the same observations give the same commands on any platform.
"""

from __future__ import annotations

import logging

from vortexnav.core.visual import closed_form_law
from vortexnav.nav.avoidance import Avoidance, VortexAvoidance
from vortexnav.nav.frontend import FrontEnd, IdentityFrontEnd
from vortexnav.nav.switching import Decision, RawRule, SwitchRule, SwitchStep
from vortexnav.nav.types import NavOutput, Observation

log = logging.getLogger(__name__)


class Navigator:
    """Teach-and-repeat navigation along a key-image database.

    Args:
        db: the key images (anything with ``keys``, a sequence of ``KeyImage``, and ``n_keys``).
        params: the controller parameters (``lambda1, lambda2, z, delta, v_hat, tau_px``, and
            the grid and ``beta`` for the default avoidance).
        frontend: matching; the paper's ideal matching by default.
        avoidance: the paper's vortex field by default.
        switch_rule: the paper's rule by default.
        safety: the opt-in safety stop (:class:`vortexnav.nav.safety.SafetyStop`), which scales
            v_hat in law (13) down to 0 when the way is not free; None (the paper) by default.
        primary: an opt-in primary task (:mod:`vortexnav.nav.primary`, e.g. ``LateralTask``)
            computing the command instead of law (13), whose ``passed(obs, index)`` may also
            declare the key image reached, and whose ``decides(obs, index, has_next)``, when
            not None, alone decides it (the switching rule's test is then ignored); None (the
            paper's s1 = [X, integral of v] with law (13), and the switching rule alone) by
            default. A task with ``observe(obs, index, matches, match)`` is given the step's
            matches with the current key image and ``match(k)``, the observation's matches
            with key image k, first.
    """

    def __init__(
        self,
        db,
        params,
        frontend: FrontEnd | None = None,
        avoidance: Avoidance | None = None,
        switch_rule: SwitchRule | None = None,
        safety=None,
        primary=None,
    ) -> None:
        self.keys = tuple(db.keys)
        if not self.keys:
            raise ValueError("the database has no key image")
        self.params = params
        self.frontend = frontend if frontend is not None else IdentityFrontEnd()
        self.avoidance = avoidance if avoidance is not None else VortexAvoidance.from_params(params)
        self.switch_rule = switch_rule if switch_rule is not None else RawRule(params.tau_px)
        self.safety = safety
        self.primary = primary
        self.key_index = 0
        self.done = False
        self.v_integral = 0.0
        self._v_hat = params.v_hat  # the v_hat of the last step's law (safety stop: scaled)

    @property
    def n_keys(self) -> int:
        return len(self.keys)

    def step(self, obs: Observation) -> NavOutput:
        """One control step on ``obs``; advances the key index when the rule says so."""
        p = self.params
        index = self.key_index
        matches = self.frontend.match(obs, self.keys[index])
        error = matches.error()
        has_next = index + 1 < self.n_keys

        def error_next():
            return self.frontend.match(obs, self.keys[index + 1]).error()

        def error_at(offset: int):
            k = index + offset
            return self.frontend.match(obs, self.keys[k]).error() if 0 <= k < self.n_keys else None

        decision = self.switch_rule.update(
            SwitchStep(matches, error, has_next, error_next, error_at, p.dt)
        )
        if self.primary is not None:
            observe = getattr(self.primary, "observe", None)
            if observe is not None:  # the task sees the step's matches first (lateral: tracks)
                observe(obs, index, matches, lambda k: self.frontend.match(obs, self.keys[k]))
            own = self.primary.decides(obs, index, has_next)
            if own is not None:  # the primary task's test alone (lateral: home at the last key)
                decision = Decision(own)
            elif not (decision.reached or decision.fallback) and self.primary.passed(obs, index):
                decision = Decision(True)  # the primary task's own test (lateral: pose past key)
        av, more, topics = self._avoid(obs)
        law_params, extra = p, dict(matches.info)
        extra.update(more)
        if self.safety is not None:
            extra.update(self.safety.update(obs.scan.points_robot, p.dt))
            law_params = p.replace(v_hat=self.safety.scale * p.v_hat)
        self._v_hat = law_params.v_hat
        if self.primary is None:  # the paper's primary task, law (13)
            cmd = closed_form_law(
                error.X, error.X_hat, obs.phi, av.alpha, self.v_integral, law_params, H=av.H
            )
        else:
            cmd, more = self.primary.command(
                obs, index, matches, error, av, self.v_integral, law_params
            )
            extra.update(more)
        if self.safety is not None and not self.safety.turn_ok:
            cmd = cmd._replace(omega=0.0)  # stopped with an obstacle in the turning circle
        v_integral = self.v_integral
        if not self.done and decision.fallback and decision.jump is not None:
            self.key_index = index + decision.jump
            log.info("key %d: relocalised to %d at t = %d ns", index, self.key_index, obs.t_ns)
            self.switch_rule.reset()
            switched = True
        elif not self.done and (decision.reached or decision.fallback):
            how = "reached" if decision.reached else "skipped (fallback)"
            log.info("key image %d %s at t = %d ns, e = %.2f px", index, how, obs.t_ns, error.e_px)
            if has_next:
                self.key_index = index + 1
                self.switch_rule.reset()
            else:
                self.done = True
            switched = True
        else:
            switched = False
        return NavOutput(
            command=cmd,
            key_index=index,
            next_key_index=self.key_index,
            switched=switched,
            done=self.done,
            fallback=decision.fallback,
            error=error,
            avoidance=av,
            phi=obs.phi,
            v_hat=law_params.v_hat,
            v_integral=v_integral,
            extra=extra,
            topics=topics,
            holds_pose=self._holds_pose(obs, index),
        )

    def _holds_pose(self, obs: Observation, index: int) -> bool:
        """Whether the primary task navigated on a pose of its own at this step (the
        paper's method: never)."""
        holds = getattr(self.primary, "holds_pose", None)
        return bool(holds(obs, index)) if holds is not None else False

    def _avoid(self, obs: Observation):
        """The avoidance's output for ``obs``, its own ``/control`` fields and JSON topics
        (both empty for the paper's vortex field, which has none of the optional hooks)."""
        av = self.avoidance
        observe = getattr(av, "observe", None)
        if observe is not None:  # an avoidance that reads the pose and time (the observer)
            observe(obs)
        out = av.update(obs.scan.points_robot)
        info, topics = getattr(av, "info", None), getattr(av, "topics", None)
        return out, (info() if info is not None else {}), (topics() if topics else {})

    @property
    def reads_odometry(self) -> bool:
        """Whether the primary task is given odometry (:meth:`applied`): the lateral task's;
        the paper's law (13) reads the applied v only."""
        return getattr(self.primary, "applied", None) is not None

    def applied(
        self,
        v: float,
        dt: float,
        omega: float | None = None,
        odometry: tuple[float, float] | None = None,
    ) -> None:
        """Integrate the linear velocity the platform applied over ``dt`` [s] into the
        integral of (v_hat - v) dt of law (13); a primary task with ``applied(v, omega, dt)``
        (lateral, image databases: odometry between resections) is given the ``odometry``
        (v [m/s], omega [rad/s]) of the step, by default v and the applied ``omega``."""
        self.v_integral += (self._v_hat - v) * dt
        hook = getattr(self.primary, "applied", None)
        if hook is not None and omega is not None:
            hook(*(odometry if odometry is not None else (v, omega)), dt)
