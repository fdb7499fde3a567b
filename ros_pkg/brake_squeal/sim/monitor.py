"""The engine's squeal-risk monitor: when to assess, what to report, for every mode of the bank.

Owns: :class:`AssessmentSchedule` (when to assess, :meth:`AssessmentSchedule.due`: the
assessments of one tick in the monitor's order), :func:`classify_mode` (one mode's
classification of its operating point, or WARN when it could not be linearised) and
:class:`RiskMonitor`: the periodic assessment at ``risk_rate_hz``, the
immediate one when an accepted input moved by more than ``risk_speed_step`` /
``risk_force_step``, level changes (reported at once), the squeal flag's changes
and the critical-speed cache; per mode of the bank a classifier (thresholds and
hysteresis apply per mode) and the bank's verdict: the level is the highest of
the modes' levels, ``squeal`` = any mode squeals, and the margins, frequency and
reason are those of the most unstable mode (highest level, then largest growth
rate). A bank of one reports exactly what the single-mode monitor did. Classification itself is
:class:`brake_squeal.sim.risk.RiskClassifier`; the eigenvalue margins come from the compiled
:class:`brake_squeal.assessment.BankLinearisation` (all modes in one kernel call, ~5 us a
mode; :func:`brake_squeal.stability.operating_point` agrees to ~1e-9 1/s), the critical
speed from its :meth:`~brake_squeal.assessment.BankLinearisation.critical_speeds` (as
:func:`brake_squeal.stability.critical_speed_exact`, all modes in ~0.1 ms; kept per force).

May import: ``assessment``, ``errors``, ``sim.messages``, ``sim.risk``.
"""

import numpy as np

from brake_squeal.assessment import BankLinearisation
from brake_squeal.errors import BrakeSquealError
from brake_squeal.sim.messages import ModeRisk, RiskReport
from brake_squeal.sim.risk import RiskAssessment, RiskClassifier, RiskLevel

__all__ = ["RiskMonitor", "AssessmentSchedule", "classify_mode"]


class AssessmentSchedule:
    """When the node assesses the risk: the periodic assessment at ``risk_rate_hz`` and an
    immediate one when the inputs moved by more than ``risk_speed_step`` [m/s] /
    ``risk_force_step`` (relative) since the last assessment.

    Used by :class:`RiskMonitor` and by the noise matrix (:mod:`brake_squeal.batch.dyno`),
    which replays the node's flag along an application.

    Parameters
    ----------
    config : NodeConfig
    f_contact : float
        The force below which friction fades [N] (the floor of the relative force step).
    """

    def __init__(self, config, f_contact):
        self._next_ns = None
        self.configure(config, f_contact)

    def configure(self, config, f_contact):
        """New settings; the next input is assessed at once."""
        self._period_ns = int(1e9 / config.risk_rate_hz)
        self._step_v, self._step_f = config.risk_speed_step, config.risk_force_step
        self._f_contact = f_contact
        self._v_eval = self._f_eval = None

    def moved(self, speed, force):
        """bool: the inputs moved by more than the steps since the last assessment (or none yet)."""
        return (self._v_eval is None or abs(speed - self._v_eval) > self._step_v
                or abs(force - self._f_eval) > self._step_f * max(self._f_eval, self._f_contact))

    def input_due(self, speed, force, stale=False):
        """bool: accepted inputs are assessed at once (:meth:`RiskMonitor.on_inputs`): the
        bank's assessment is STALE or the inputs :meth:`moved`."""
        return stale or self.moved(speed, force)

    def due(self, now, speed, force, inputs=True, stale=False):
        """The assessments one tick at ``now`` [ns] makes, in :class:`RiskMonitor`'s order:
        the input-triggered one (:meth:`RiskMonitor.on_inputs`, when ``inputs`` were
        accepted), then the periodic one (:meth:`RiskMonitor.on_tick`).

        Returns
        -------
        list of bool
            One entry an assessment, ``True`` for the periodic one; call :meth:`evaluated`
            after each.
        """
        due = [False] if inputs and self.input_due(speed, force, stale) else []
        if self.periodic_due(now):
            due.append(True)
        return due

    def evaluated(self, speed, force):
        """An assessment of these inputs was made."""
        self._v_eval, self._f_eval = speed, force

    @property
    def next_periodic_ns(self):
        """int or None: the time [ns] from which :meth:`periodic_due` returns True (None before
        its first call). Until then a tick with inputs that did not :meth:`moved` makes no
        assessment: a replay may skip it (:mod:`brake_squeal.batch.dyno`)."""
        return self._next_ns

    def periodic_due(self, now):
        """bool: the periodic assessment is due at ``now`` [ns] (call once per tick; a clock
        that jumps back by more than 10 periods restarts the schedule)."""
        period = self._period_ns
        if self._next_ns is None or now < self._next_ns - 10 * period:
            self._next_ns = now
        if now < self._next_ns:
            return False
        self._next_ns += period
        if self._next_ns <= now:
            self._next_ns = now + period
        return True


def classify_mode(classifier, op, why="cannot assess"):
    """One mode's assessment of its operating point, with its classifier's hysteresis.

    Parameters
    ----------
    classifier : RiskClassifier
    op : OperatingPoint or None
        None: the mode could not be linearised (the classifier restarts; WARN, not squeal).
    why : str
        The reason reported for ``op is None``.

    Returns
    -------
    RiskAssessment
    """
    if op is None:
        classifier.reset()
        return RiskAssessment(RiskLevel.WARN, False, why)
    return classifier.classify(op)


class _Mode:
    """One mode's classifier, latest assessment, operating point and critical speed."""

    def __init__(self, name, thresholds):
        self.name = name
        self.classifier = RiskClassifier(thresholds)
        self.assessment = None
        self.op = None
        self.critical_speed = 0.0

    def risk(self):
        return ModeRisk(self.name, self.assessment, self.op, self.critical_speed)


class RiskMonitor:
    """Assess the squeal risk of the held operating point and decide what is published.

    Parameters
    ----------
    bank : Bank
    config : NodeConfig
    hopfs : sequence of HopfPoint or None
        Hopf point of each mode.

    Attributes
    ----------
    assessment : RiskAssessment
        The bank's latest assessment.
    op : OperatingPoint or None
        The most unstable mode's operating point (None while STALE).
    critical_speed : float
        The bank's critical speed: the highest of the modes' (speed where the
        growth rate crosses ``squeal_on`` at the held force) [m/s].
    modes : tuple of ModeRisk
        Each mode's latest assessment, in bank order.
    level_changes, emitted : int
    """

    def __init__(self, bank, config, hopfs):
        self.assessment = RiskAssessment(RiskLevel.STALE, False, "no input yet")
        self._modes = []
        self.op = None
        self.critical_speed = 0.0
        self.level_changes = 0
        self.emitted = 0
        self._last_squeal = None
        self.schedule = AssessmentSchedule(config, bank.shared.f_contact)
        self._thresholds = config.thresholds
        self.configure(bank, config, hopfs)

    def configure(self, bank, config, hopfs, model_changed=True):
        """New parameters: re-evaluate at the next tick (thresholds/model changes drop the caches)."""
        th = config.thresholds
        if len(self._modes) != bank.n_modes or [m.name for m in self._modes] != list(bank.names):
            self._modes = [_Mode(n, th) for n in bank.names]
            for m in self._modes:
                m.assessment = m.classifier.stale("no input yet")
        for m in self._modes:
            if th != m.classifier.thresholds:
                m.classifier.set_thresholds(th)
            if model_changed:
                m.op = None                   # a new model: linearise again
        if model_changed:
            #: Every mode's linearisation in one compiled call (BankLinearisation).
            self.linearisation = BankLinearisation(bank.modes, hopfs)
        if model_changed or th != self._thresholds:
            self._crit = None                 # (force, critical speed of each mode)
        self._thresholds = th
        self.bank, self.config = bank, config
        self.schedule.configure(config, bank.shared.f_contact)

    @property
    def thresholds(self):
        """RiskThresholds in use."""
        return self._thresholds

    @property
    def modes(self):
        """tuple of ModeRisk: each mode's latest assessment, in bank order."""
        return tuple(m.risk() for m in self._modes)

    def on_inputs(self, now, speed, force, stale_reason, out):
        """Accepted inputs at ``now`` [ns]: re-assess at once if they moved by more than the steps.

        ``stale_reason(now) -> str`` says why the inputs are too old ("" when fresh).
        """
        if self.schedule.input_due(speed, force, self.assessment.level is RiskLevel.STALE):
            self.assess(now, speed, force, stale_reason, False, out)

    def on_tick(self, now, speed, force, stale_reason, out):
        """The periodic assessment at ``risk_rate_hz`` (call once per tick)."""
        if self.schedule.periodic_due(now):
            self.assess(now, speed, force, stale_reason, True, out)

    def _critical_speeds(self, force, refresh):
        """Every mode's critical speed at ``force`` (one compiled call; kept while the force
        stays within 2 % + 0.5 N, and between periodic assessments)."""
        cached = self._crit               # dropped by configure on new thresholds or model
        if cached is not None and (
                not refresh or abs(force - cached[0]) <= 0.02 * max(force, 1.0) + 0.5):
            return cached[1]
        try:
            vcs = self.linearisation.critical_speeds(force, self._thresholds.squeal_on).tolist()
        except (BrakeSquealError, ValueError, ArithmeticError):
            vcs = [0.0] * len(self._modes)
        self._crit = (force, vcs)
        return vcs

    def _assess_modes(self, speed, force, periodic):
        """Linearise every mode at the held inputs (one compiled call; a mode whose inputs and
        parameters did not change keeps its linearisation) and classify each with its own
        hysteresis."""
        modes, why = self._modes, ""
        try:
            if any(m.op is None or m.op.speed != speed or m.op.force != force for m in modes):
                ops = self.linearisation.operating_points(speed, force)
            else:
                ops = [m.op for m in modes]
        except (BrakeSquealError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            ops, why = [None] * len(modes), f"cannot assess: {exc}"
        vcs = self._critical_speeds(force, refresh=periodic)
        for m, op, vc in zip(modes, ops, vcs):
            m.op = op
            m.assessment = classify_mode(m.classifier, op, why)
            m.critical_speed = float(vc)

    def _verdict(self):
        """(bank assessment, most unstable mode) from the modes' assessments."""
        modes = self._modes
        if len(modes) == 1:
            return modes[0].assessment, modes[0]

        def rank(m):
            g = -np.inf if m.op is None else m.op.max_real_part
            return (int(m.assessment.level), g if g == g else -np.inf)
        top = max(modes, key=rank)
        squealing = [m.name for m in modes if m.assessment.squeal]
        reason = f"mode {top.name}: {top.assessment.reason}"
        others = [n for n in squealing if n != top.name]
        if others:
            reason += f"; also squealing: {', '.join(others)}"
        return RiskAssessment(top.assessment.level, bool(squealing), reason), top

    def assess(self, now, speed, force, stale_reason, periodic, out):
        """Assess every mode at the held inputs; append what is due to ``out`` (TickOutputs).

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
            one (reported only on a level change of the bank or of a mode).
        out : TickOutputs
        """
        prev = self.assessment
        prev_levels = [m.assessment.level for m in self._modes]
        reason = stale_reason(now)
        if reason:
            if prev.level is RiskLevel.STALE and prev.reason == reason:
                a = prev
            else:
                for m in self._modes:
                    m.assessment, m.op = m.classifier.stale(reason), None
                a = RiskAssessment(RiskLevel.STALE, False, str(reason))
            top = None
        else:
            self._assess_modes(speed, force, periodic)
            self.schedule.evaluated(speed, force)
            a, top = self._verdict()
            self.critical_speed = max(m.critical_speed for m in self._modes)
        self.assessment = a
        self.op = None if top is None else top.op
        changed = a.level != prev.level
        if changed:
            self.level_changes += 1
        if periodic or changed or prev_levels != [m.assessment.level for m in self._modes]:
            out.risks.append(RiskReport.build(now, a, None if top is None else top.risk(),
                                              speed, force, self.modes))
            self.emitted += 1
        if a.squeal != self._last_squeal:
            self._last_squeal = a.squeal
            out.squeal.append((now, bool(a.squeal)))
