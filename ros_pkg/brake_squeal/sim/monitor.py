"""The engine's squeal-risk monitor: when to assess, what to report.

Owns: :class:`RiskMonitor`: the periodic assessment at ``risk_rate_hz``, the
immediate one when an accepted input moved by more than ``risk_speed_step`` /
``risk_force_step``, level changes (reported at once), the squeal flag's changes
and the critical-speed cache. Classification itself is
:class:`brake_squeal.sim.risk.RiskClassifier`; the eigenvalue margins come from
:func:`brake_squeal.stability.operating_point`.

May import: the core, :mod:`brake_squeal.sim.risk`, :mod:`brake_squeal.sim.messages`.
"""

import numpy as np

from brake_squeal import stability
from brake_squeal.errors import BrakeSquealError
from brake_squeal.sim.messages import RiskReport
from brake_squeal.sim.risk import RiskAssessment, RiskClassifier, RiskLevel

__all__ = ["RiskMonitor"]


class RiskMonitor:
    """Assess the squeal risk of the held operating point and decide what is published.

    Parameters
    ----------
    params : ModelParams
    config : NodeConfig
    hopf : HopfPoint or None
        Hopf point of ``params``.

    Attributes
    ----------
    assessment : RiskAssessment
        The latest assessment.
    op : OperatingPoint or None
        Its operating point (None while STALE).
    critical_speed : float
        Speed where the growth rate crosses ``squeal_on`` at the held force [m/s].
    level_changes, emitted : int
    """

    def __init__(self, params, config, hopf):
        self.classifier = RiskClassifier(config.thresholds)
        self.assessment = self.classifier.stale("no input yet")
        self.op = None
        self.critical_speed = 0.0
        self.level_changes = 0
        self.emitted = 0
        self._last_squeal = None
        self._v_eval = self._f_eval = None
        self._crit = None          # (force, threshold, critical speed)
        self._next_ns = None
        self.configure(params, config, hopf)

    def configure(self, params, config, hopf, model_changed=True):
        """New parameters: re-evaluate at the next tick (thresholds/model changes drop the cache)."""
        if config.thresholds != self.classifier.thresholds:
            self.classifier.set_thresholds(config.thresholds)
            self._crit = None
        if model_changed:
            self._crit = None
        self.params, self.config, self.hopf = params, config, hopf
        self._period_ns = int(1e9 / config.risk_rate_hz)
        self._v_eval = None

    @property
    def thresholds(self):
        """RiskThresholds in use."""
        return self.classifier.thresholds

    def on_inputs(self, now, speed, force, stale_reason, out):
        """Accepted inputs at ``now`` [ns]: re-assess at once if they moved by more than the steps.

        ``stale_reason(now) -> str`` says why the inputs are too old ("" when fresh).
        """
        c = self.config
        if self.assessment.level is RiskLevel.STALE or self._v_eval is None \
                or abs(speed - self._v_eval) > c.risk_speed_step \
                or abs(force - self._f_eval) > c.risk_force_step * max(self._f_eval,
                                                                       self.params.f_contact):
            self.assess(now, speed, force, stale_reason, False, out)

    def on_tick(self, now, speed, force, stale_reason, out):
        """The periodic assessment at ``risk_rate_hz`` (call once per tick)."""
        period = self._period_ns
        if self._next_ns is None or now < self._next_ns - 10 * period:
            self._next_ns = now
        if now >= self._next_ns:
            self.assess(now, speed, force, stale_reason, True, out)
            self._next_ns += period
            if self._next_ns <= now:
                self._next_ns = now + period

    def _critical_speed(self, force, refresh):
        th = self.classifier.thresholds.squeal_on
        cached = self._crit
        if cached is not None and cached[1] == th and (
                not refresh or abs(force - cached[0]) <= 0.02 * max(force, 1.0) + 0.5):
            return cached[2]
        if cached is not None and not refresh:
            return cached[2]
        try:
            vc = stability.critical_speed_exact(self.params, force, threshold=th)
            if vc is None:
                g = stability.operating_point(self.params, 20.0, force, self.hopf).max_real_part
                vc = 20.0 if g > th else 0.0
        except (BrakeSquealError, ValueError, ArithmeticError):
            vc = 0.0
        self._crit = (force, th, float(vc))
        return float(vc)

    def assess(self, now, speed, force, stale_reason, periodic, out):
        """Assess at the held inputs; append what is due to ``out`` (TickOutputs).

        Parameters
        ----------
        now : int
            Node clock [ns].
        speed, force : float
            Held sliding speed [m/s] and brake force [N].
        stale_reason : callable
            ``stale_reason(now) -> str``: why the inputs are too old ("" when fresh).
        periodic : bool
            A periodic evaluation (always reported) rather than an input-triggered
            one (reported only on a level change).
        out : TickOutputs
        """
        prev = self.assessment
        op = None
        reason = stale_reason(now)
        if reason:
            a = prev if prev.level is RiskLevel.STALE and prev.reason == reason \
                else self.classifier.stale(reason)
        else:
            try:
                op = stability.operating_point(self.params, speed, force, self.hopf)
                a = self.classifier.classify(op)
            except (BrakeSquealError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                self.classifier.reset()
                a = RiskAssessment(RiskLevel.WARN, False, f"cannot assess: {exc}")
            self._v_eval, self._f_eval = speed, force
            self.critical_speed = self._critical_speed(force, refresh=periodic)
        self.assessment, self.op = a, op
        changed = a.level != prev.level
        if changed:
            self.level_changes += 1
        if periodic or changed:
            out.risks.append(RiskReport.build(now, a, op, speed, force, self.critical_speed))
            self.emitted += 1
        if a.squeal != self._last_squeal:
            self._last_squeal = a.squeal
            out.squeal.append((now, bool(a.squeal)))
