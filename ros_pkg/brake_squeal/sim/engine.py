"""The node's simulation engine, without ROS: held inputs, block integration
against a clock, decimated state output, the Ydot window summary and the
squeal-risk assessment.

:class:`brake_squeal.ros.node.BrakeSquealNode` drives it in real time from DDS
topics; ``brake-squeal resimulate`` drives it offline from recorded inputs.
Both feed the same input checks and the same integration schedule, so an
offline re-run sees what the node saw. Outputs leave through three callbacks:

``on_state(ns, values)``
    a VibrationState is due at node-clock time ``ns`` [ns]; ``values`` are
    its 11 float64 fields in message order (all finite).
``on_risk(ns, assessment, op, speed, force, critical_speed)``
    a SquealRisk is due (periodic at ``risk_rate_hz`` or on a level change).
``on_squeal(flag)``
    the squeal flag changed.
"""

import math
import time

import numpy as np

from brake_squeal import cea, signals, stability
from brake_squeal.sim.cdr import CdrError, parse_fluid_pressure, parse_joint_state
from brake_squeal.errors import BrakeSquealError, DivergenceError
from brake_squeal.sim.risk import RiskAssessment, RiskClassifier, RiskLevel
from brake_squeal.transient import Integrator, default_dt

__all__ = ["InputTrack", "Engine", "SAMPLES_PER_PERIOD", "CLOCK_JUMP_NS"]

#: Output samples per period of the coalescence frequency (resolves ~7.2 kHz).
SAMPLES_PER_PERIOD = 8
#: The clock may go back by this much before it counts as jumped [ns].
CLOCK_JUMP_NS = 1_000_000
#: Stamps this far ahead of a clock that jumped back are stale; a stamp this close
#: to the new clock re-synchronises the input's stamp order [ns].
STAMP_RESYNC_NS = 500_000_000


def _fin(x, default=0.0):
    x = float(x)
    return x if math.isfinite(x) else default


class InputTrack:
    """Counters and held value of one input topic.

    Attributes
    ----------
    topic : str
    received, accepted : int
    rejected : dict of str to int
        Rejections by reason (``non_finite``, ``negative``, ``out_of_range``,
        ``empty``, ``no_velocity``, ``joint_not_found``, ``stamp_backwards``,
        ``undecodable``).
    value : float or None
        Last good value (Pa or rad/s).
    last_accept_ns : int or None
        Node-clock time of the last accepted sample [ns].
    """

    def __init__(self, topic):
        self.topic = topic
        self.received = 0
        self.accepted = 0
        self.rejected = {}
        self.queue_full = 0
        self.value = None
        self.last_accept_ns = None
        self.last_stamp_ns = None
        self.last_reject = ""
        self.stamp_resyncs = 0

    @property
    def rejected_total(self):
        """int: all rejections."""
        return sum(self.rejected.values())

    def reject(self, reason, detail=""):
        """Count a rejected sample."""
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.last_reject = f"{reason}{': ' + detail if detail else ''}"

    def check_stamp(self, st, now=None):
        """False (and counted) if the header stamp ``st`` [ns] goes backwards; 0 = unstamped.

        After the node clock jumped back (``now`` [ns] far behind the last stamp), a
        stamp close to the new clock re-synchronises instead: the source's clock
        jumped too (simulated time, a replayed recording started over).
        """
        if st and self.last_stamp_ns is not None and st < self.last_stamp_ns:
            if now is not None and self.last_stamp_ns - now > STAMP_RESYNC_NS \
                    and abs(st - now) <= STAMP_RESYNC_NS:
                self.stamp_resyncs += 1
            else:
                self.reject("stamp_backwards", f"{(self.last_stamp_ns - st) * 1e-9:.3g} s back")
                return False
        if st:
            self.last_stamp_ns = st
        return True

    def age_s(self, now_ns):
        """Seconds since the last accepted sample (inf if none)."""
        return math.inf if self.last_accept_ns is None else (now_ns - self.last_accept_ns) * 1e-9


class Engine:
    """Simulation engine of ``brake_squeal_node`` (see the module docstring).

    Parameters
    ----------
    params : ModelParams
    config : NodeConfig
    pressure_topic, wheel_topic : str
        Names used in the input tracks (diagnostics, reasons).
    on_state, on_risk, on_squeal : callable, optional
        Output callbacks.
    """

    def __init__(self, params, config, pressure_topic="/brake/pressure", wheel_topic="/wheel/speed",
                 on_state=None, on_risk=None, on_squeal=None):
        self.on_state = on_state or (lambda ns, values: None)
        self.on_risk = on_risk or (lambda *a: None)
        self.on_squeal = on_squeal or (lambda flag: None)
        self.in_pressure = InputTrack(pressure_topic)
        self.in_wheel = InputTrack(wheel_topic)
        self.inputs = (self.in_pressure, self.in_wheel)
        self.params, self.config = params, config
        self.speed = 0.0
        self.force = params.F_brake
        self.classifier = RiskClassifier(config.thresholds)
        self.assessment = self.classifier.stale("no input yet")
        self.op = None
        self.level_changes = 0
        self._last_squeal = None
        self._v_eval = self._f_eval = None
        self._crit = None          # (force, threshold, critical speed)
        self.critical_speed = 0.0
        self._origin_ns = None
        self._steps = 0
        self._next_state_step = 0.0
        self._next_risk_ns = None
        self.sim_ns = 0
        self.overruns = 0
        self.capped_ticks = 0
        self.skipped_s = 0.0
        self.integrated_s = 0.0    # simulated time actually integrated [s] (skips excluded)
        self.clock_jumps = 0
        self.divergences = 0
        self.last_divergence = ""
        self.nonfinite_skipped = 0
        self.step_wall_s = 0.0
        self.published_states = 0
        self.published_risks = 0
        self.summary = (0.0, 0.0, 0.0)
        self._next_summary_ns = 0
        self._hann = None
        self.configure(params, config, first=True)

    # ------------------------------------------------------------ set-up
    def configure(self, p, c, first=False):
        """(Re)build everything derived from the parameters (between blocks only).

        Parameters
        ----------
        p : ModelParams
        c : NodeConfig
        first : bool
            Initial set-up.
        """
        model_changed = first or p != self.params
        dt_new = default_dt(p, c.steps_per_period)
        if first:
            self.integrator = Integrator(p, dt=dt_new)
        elif model_changed:
            self.integrator.set_params(p)
        if model_changed:
            self.hopf = cea.hopf_point(p, 0.0, 5.0)
            self._crit = None
        if first or dt_new != self.integrator.dt:
            if not first and self._origin_ns is not None:
                self._origin_ns = self.sim_ns        # re-base the step count on the new dt
                self._steps = 0
                self._next_state_step = 0.0
            self.integrator.dt = dt_new
        if first or c.thresholds != self.config.thresholds:
            self.classifier.set_thresholds(c.thresholds)
            self._crit = None
        self.params, self.config = p, c
        dt = self.integrator.dt
        self._dec = max(1, int(round(c.steps_per_period / SAMPLES_PER_PERIOD)))
        self.sample_rate_hz = 1.0 / (self._dec * dt)
        self._cap_steps = max(1, int(4 * c.block_period / dt))
        self._block_steps = max(1, int(c.block_period / dt))
        self._state_steps = 1.0 / (c.state_rate_hz * dt)
        self._risk_period_ns = int(1e9 / c.risk_rate_hz)
        m = self._cap_steps // self._dec + 2
        if first or self._out.shape[0] < m:
            self._out, self._out_mu = np.empty((m, 4)), np.empty(m)
        w = max(8, int(round(c.summary_window * self.sample_rate_hz)))
        if first or w != self._ring.size:
            self._ring = np.zeros(w)
            self._ring_i = 0
            self._ring_n = 0
        self._v_eval = None   # re-evaluate the risk with the new parameters

    def warm_up(self):
        """Load the compiled kernel and the eigenvalue code (keeps the first tick short)."""
        self.integrator.advance(10, 2.5, 100.0, self._dec, self._out, self._out_mu)
        self.integrator.state[:] = 0.0
        stability.operating_point(self.params, 2.5, 100.0, self.hopf)

    # ------------------------------------------------------------ inputs
    def accept_pressure(self, stamp_ns, pa, now):
        """Check a pressure sample [Pa]; hold it as the brake force if good.

        Parameters
        ----------
        stamp_ns : int
            Header stamp [ns] (0 = unstamped).
        pa : float
            Brake pressure [Pa].
        now : int
            Node clock [ns].

        Returns
        -------
        bool
            True if accepted.
        """
        inp, c = self.in_pressure, self.config
        if not math.isfinite(pa):
            inp.reject("non_finite", repr(pa))
            return False
        if pa < 0.0:
            inp.reject("negative", f"{pa:g} Pa")
            return False
        if pa > c.max_pressure:
            inp.reject("out_of_range", f"{pa:g} Pa > max_pressure")
            return False
        if not inp.check_stamp(stamp_ns, now):
            return False
        inp.value, inp.last_accept_ns, inp.accepted = pa, now, inp.accepted + 1
        self.force = pa * c.force_per_pascal
        return True

    def accept_wheel(self, stamp_ns, names, vel, now):
        """Check a JointState sample; hold its wheel speed as the sliding speed if good.

        Parameters
        ----------
        stamp_ns : int
            Header stamp [ns].
        names : list of str or int
            Joint names (or just their count when ``wheel_joint`` is empty).
        vel : sequence of float
            Velocities [rad/s].
        now : int
            Node clock [ns].

        Returns
        -------
        bool
        """
        inp, c = self.in_wheel, self.config
        want = bool(c.wheel_joint)
        if len(vel) == 0:
            n_names = len(names) if want else names
            inp.reject("empty" if n_names == 0 else "no_velocity")
            return False
        if want:
            try:
                i = names.index(c.wheel_joint)
            except ValueError:
                inp.reject("joint_not_found", repr(c.wheel_joint))
                return False
            if i >= len(vel):
                inp.reject("no_velocity", f"{c.wheel_joint!r} has no velocity entry")
                return False
        else:
            i = 0
        w = vel[i]
        if not math.isfinite(w):
            inp.reject("non_finite", repr(w))
            return False
        v = w * c.pad_radius
        if abs(v) > c.max_sliding_speed:
            inp.reject("out_of_range", f"|v| = {abs(v):g} m/s > max_sliding_speed")
            return False
        if not inp.check_stamp(stamp_ns, now):
            return False
        inp.value, inp.last_accept_ns, inp.accepted = w, now, inp.accepted + 1
        self.speed = v
        return True

    def take_pressure(self, raw, now, fallback):
        """Count, parse and check a serialized FluidPressure.

        Parameters
        ----------
        raw : bytes
            CDR payload (fast path: :func:`brake_squeal.sim.cdr.parse_fluid_pressure`).
        now : int
            Node clock [ns].
        fallback : callable
            ``fallback(raw) -> message`` for payloads the fast path does not take
            (any exception there counts the sample as undecodable).

        Returns
        -------
        bool
            True if accepted.
        """
        self.in_pressure.received += 1
        try:
            st, pa = parse_fluid_pressure(raw)
        except CdrError:
            try:
                msg = fallback(raw)
                st = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                pa = float(msg.fluid_pressure)
            except Exception:  # noqa: BLE001 - whatever the decoder raises
                self.in_pressure.reject("undecodable")
                return False
        return self.accept_pressure(st, pa, now)

    def take_wheel(self, raw, now, fallback):
        """Count, parse and check a serialized JointState (see :meth:`take_pressure`)."""
        self.in_wheel.received += 1
        want = bool(self.config.wheel_joint)
        try:
            st, names, vel = parse_joint_state(raw, want)
        except CdrError:
            try:
                msg = fallback(raw)
                st = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                names = list(msg.name) if want else len(msg.name)
                vel = [float(x) for x in msg.velocity]
            except Exception:  # noqa: BLE001
                self.in_wheel.reject("undecodable")
                return False
        return self.accept_wheel(st, names, vel, now)

    # ------------------------------------------------------------ integration
    def integrate_to(self, now):
        """Integrate the simulated time up to the clock ``now`` [ns] (one kernel call).

        At most ``4 * block_period`` of simulated time per call; if the
        simulation is behind by more than ``max_lag`` it skips ahead and counts
        an overrun; a clock that jumps back re-bases the schedule.
        """
        dt = self.integrator.dt
        if self._origin_ns is None or now < self.sim_ns - CLOCK_JUMP_NS:
            if self._origin_ns is not None:
                self.clock_jumps += 1
                for inp in self.inputs:
                    if inp.last_accept_ns is not None and inp.last_accept_ns > now:
                        inp.last_accept_ns = now
            self._origin_ns, self._steps, self._next_state_step = now, 0, 0.0
            self.sim_ns = now
            return
        target = int((now - self._origin_ns) * 1e-9 / dt)
        behind = target - self._steps
        if behind <= 0:
            return
        if behind * dt > self.config.max_lag:
            skip = behind - self._block_steps
            self._steps += skip
            self.skipped_s += skip * dt
            self.overruns += 1
            behind = self._block_steps
            if self._next_state_step < self._steps:
                self._next_state_step = float(self._steps)
        n = behind
        if n > self._cap_steps:
            n = self._cap_steps
            self.capped_ticks += 1
        self._advance(n)

    def _advance(self, n):
        """Integrate ``n`` steps (rounded down to whole output samples) in one kernel call
        and emit the states that fall due, from the decimated samples."""
        dec = self._dec
        n -= n % dec        # whole samples: the kernel's decimation phase stays 0 at call ends
        if n <= 0:
            return
        integ, dt = self.integrator, self.integrator.dt
        t0 = time.perf_counter()
        steps0 = self._steps
        try:
            states, mus = integ.advance(n, self.speed, self.force, dec, self._out, self._out_mu)
        except DivergenceError as exc:
            self.divergences += 1
            self.last_divergence = str(exc)
            integ.state[:] = 0.0   # restart from rest; the state is never published non-finite
            states = self._out[:0]
        k = states.shape[0]
        if k:
            self._push(states[:, 3])
        self._steps = steps0 + n
        self.integrated_s += n * dt
        self.sim_ns = self._origin_ns + int(round(self._steps * dt * 1e9))
        while self._next_state_step <= self._steps:
            j = max(0, math.ceil((self._next_state_step - steps0) / dec) - 1)
            if j < k:
                ns = self._origin_ns + int(round((steps0 + (j + 1) * dec) * dt * 1e9))
                self._emit_state(states[j], float(mus[j]), ns)
            self._next_state_step += self._state_steps
        self.step_wall_s += time.perf_counter() - t0

    def _push(self, y):
        ring, w = self._ring, self._ring.size
        k = y.size
        if k >= w:
            ring[:] = y[-w:]
            self._ring_i, self._ring_n = 0, w
            return
        i = self._ring_i
        first = min(k, w - i)
        ring[i:i + first] = y[:first]
        if k > first:
            ring[:k - first] = y[first:]
        self._ring_i = (i + k) % w
        self._ring_n = min(w, self._ring_n + k)

    def window(self):
        """Ydot samples of the summary window, oldest first [m/s]."""
        if self._ring_n < self._ring.size:
            return self._ring[:self._ring_n]
        i = self._ring_i
        return np.concatenate((self._ring[i:], self._ring[:i]))

    def _emit_state(self, s, mu, ns):
        x, y, xd, yd = float(s[0]), float(s[1]), float(s[2]), float(s[3])
        if ns >= self._next_summary_ns:
            # the window summary is refreshed once per window, not per message
            self.summary = self.window_summary()
            self._next_summary_ns = ns + int(1e9 * self.config.summary_window)
        peak, rms, freq = self.summary
        vals = (x, y, xd, yd, mu, self.speed, self.force, self._ring_n / self.sample_rate_hz,
                peak, rms, freq)
        if not math.isfinite(math.fsum(vals)):
            self.nonfinite_skipped += 1
            return
        self.on_state(ns, vals)
        self.published_states += 1

    def window_summary(self):
        """(peak |Ydot| [m/s], RMS [m/s], dominant frequency [Hz]) of the window."""
        y = self.window()
        if self._hann is None or self._hann.size != y.size:
            self._hann = np.hanning(y.size) if y.size >= 4 else None
        return signals.window_summary(y, self.sample_rate_hz, hann=self._hann)

    # ------------------------------------------------------------ risk
    def stale_reason(self, now):
        """Why the risk is STALE at ``now`` [ns] ("" when both inputs are fresh)."""
        timeout = self.config.input_timeout
        for inp in self.inputs:
            age = inp.age_s(now)
            if age == math.inf:
                return f"no valid sample on {inp.topic} yet"
            if age > timeout:
                return f"{inp.topic} silent for {age:.2f} s (> input_timeout {timeout:g} s)"
        return ""

    def maybe_assess(self, now):
        """Re-assess at once if an accepted input moved by more than the risk steps."""
        c = self.config
        if self.assessment.level is RiskLevel.STALE or self._v_eval is None:
            self.assess(now, periodic=False)
            return
        if (abs(self.speed - self._v_eval) > c.risk_speed_step
                or abs(self.force - self._f_eval) > c.risk_force_step * max(self._f_eval,
                                                                           self.params.f_contact)):
            self.assess(now, periodic=False)

    def periodic_risk(self, now):
        """The periodic assessment at ``risk_rate_hz`` (call once per tick)."""
        if self._next_risk_ns is None or now < self._next_risk_ns - 10 * self._risk_period_ns:
            self._next_risk_ns = now
        if now >= self._next_risk_ns:
            self.assess(now, periodic=True)
            self._next_risk_ns += self._risk_period_ns
            if self._next_risk_ns <= now:
                self._next_risk_ns = now + self._risk_period_ns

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

    def assess(self, now, periodic):
        """Assess the squeal risk at the held inputs; emit risk/squeal as due.

        Parameters
        ----------
        now : int
            Node clock [ns].
        periodic : bool
            A periodic evaluation (always emitted) rather than an input-triggered
            one (emitted only on a level change).
        """
        prev = self.assessment
        reason = self.stale_reason(now)
        op = None
        if reason:
            a = prev if prev.level is RiskLevel.STALE and prev.reason == reason \
                else self.classifier.stale(reason)
        else:
            v, f = self.speed, self.force
            try:
                op = stability.operating_point(self.params, v, f, self.hopf)
                a = self.classifier.classify(op)
            except (BrakeSquealError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                self.classifier.reset()
                a = RiskAssessment(RiskLevel.WARN, False, f"cannot assess: {exc}")
            self._v_eval, self._f_eval = v, f
            self.critical_speed = self._critical_speed(f, refresh=periodic)
        self.assessment, self.op = a, op
        changed = a.level != prev.level
        if changed:
            self.level_changes += 1
        if periodic or changed:
            self.on_risk(now, a, op, _fin(self.speed), _fin(self.force), self.critical_speed)
            self.published_risks += 1
        if a.squeal != self._last_squeal:
            self._last_squeal = a.squeal
            self.on_squeal(bool(a.squeal))
