"""The real-time simulation engine without ROS: one step method, typed statistics.

Owns: :class:`Engine` (held inputs, block integration of every mode of the bank
against a clock in one kernel call, the decimated state output as the modal
superposition plus each mode's own, the window summaries and the risk monitor,
stepped by :meth:`Engine.assess` and :meth:`Engine.advance`, or many steps at once by
:meth:`Engine.run` through the same integration path), :class:`StateBlock` (the states of
one or many steps as arrays) and :class:`EngineStats` (a consistent snapshot
of its counters for diagnostics and final counts, readable from any thread while
another steps: :meth:`Engine.stats`).

A bank of one mode (every single-mode parameter file) gives exactly the
outputs of the single-mode engine; ``tests/data/single_mode_golden.json`` holds
them. With several modes all modes are driven by the same speed and force, each
at its own step (see :class:`~brake_squeal.transient.BankIntegrator`); the
engine counts time in steps of the reference mode (the highest coalescence
frequency), whose decimation sets the common output sample rate.

The step contract, in the spirit of scipy's ``OdeSolver.step()``: a driver steps the
engine once per ``block_period`` with the node clock and the input payloads taken since
the last step, in two halves, and publishes what each returns (a
:class:`~brake_squeal.sim.messages.TickOutputs`):
``risk = engine.assess(now_ns, samples)``, then ``states = engine.advance(now_ns)``.
:meth:`Engine.tick` is both halves in one call. The node (``brake_squeal.ros``) drives it
in real time from DDS, ``resimulate`` (:mod:`brake_squeal.bag.resimulate`) from a
recording as fast as it can, the tests without either; both drivers through
:func:`brake_squeal.sim.outputs.step`, which also encodes the outputs, so an offline
re-run sees (and records) what the node saw. Per step, in this order:

1. a clock that jumped back re-bases the schedule (and the inputs' stamp checks);
2. take the samples (decode, check; counted by reason when rejected);
3. if an accepted input moved by more than the risk steps: assess the new inputs at
   once (a level change is reported immediately);
4. the periodic assessment at ``risk_rate_hz`` (1 to 4: :meth:`Engine.assess`);
5. integrate the simulated time up to ``now_ns`` with the inputs held until now
   (one kernel call of at most ``4 * block_period``; more than ``max_lag``
   behind: skip ahead and count an overrun) and emit the VibrationStates that
   fall due at ``state_rate_hz``; then hold the new inputs (:meth:`Engine.advance`).

The assessment needs the inputs only, not the state, so it comes before the
integration: a driver publishes the step's risk reports and squeal-flag changes
before the kernel runs (the node does). The outputs are the same as in the order
"integrate, take, assess" of the first round, message for message
(``tests/data/single_mode_golden.json``).

A driver may also step between its periodic steps, as soon as an input arrives
that moves the risk (:meth:`Engine.moves` tells, without changing anything): the step
integrates up to that input's arrival and assesses at once, so the input-to-risk latency
does not include the wait for the next periodic step (the node does this).

The engine owns every counter of its inputs, including the driver's finding that a
subscription queue was full (:meth:`Engine.count_queue_full`).

May import: the core (``assessment``, ``bank``, ``errors``, ``transient``), ``sim.cdr``,
``sim.inputs``, ``sim.messages``, ``sim.monitor``, ``sim.risk``, ``sim.state_kernels``,
``sim.topics``, ``sim.window``; no ROS, no MCAP.
"""

import contextlib
import math
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from brake_squeal import assessment
from brake_squeal.bank import Bank
from brake_squeal.errors import DivergenceError
from brake_squeal.sim.cdr import CdrError
from brake_squeal.sim.inputs import PressureInput, WheelInput
from brake_squeal.sim.messages import TickOutputs
from brake_squeal.sim.monitor import RiskMonitor
from brake_squeal.sim import state_kernels
from brake_squeal.sim.risk import RiskLevel
from brake_squeal.sim.topics import resolve
from brake_squeal.sim.window import YdotWindow
from brake_squeal.transient import BankIntegrator

__all__ = ["Engine", "EngineStats", "InputStats", "SAMPLES_PER_PERIOD", "CLOCK_JUMP_NS"]

#: Output samples per period of the coalescence frequency (resolves ~7.2 kHz).
SAMPLES_PER_PERIOD = 8
#: Risk reports kept in :attr:`Engine.reports` (80 s at the default 50 Hz).
REPORTS_KEPT = 4096
#: The clock may go back by this much before it counts as jumped [ns].
CLOCK_JUMP_NS = 1_000_000


@dataclass(frozen=True)
class InputStats:
    """Snapshot of one input track (see :class:`~brake_squeal.sim.inputs.InputTrack`)."""

    topic: str
    received: int
    accepted: int
    rejected_total: int
    rejected: dict
    last_reject: str
    queue_full: int
    stamp_resyncs: int
    value: float
    last_accept_ns: int


@dataclass(frozen=True)
class EngineStats:
    """A consistent snapshot of the engine, read in one go (diagnostics, final counts).

    Times in ns on the node clock unless named otherwise.

    Attributes
    ----------
    now_ns : int
        Clock time of the snapshot.
    sim_ns : int
        Simulated time reached (same clock); ``now_ns - sim_ns`` is the lag.
    integrated_s, skipped_s : float
        Simulated time integrated, and skipped after overruns [s].
    overruns, capped_ticks, clock_jumps, divergences, nonfinite_skipped : int
    last_divergence : str
    step_wall_s : float
        Wall time spent in the kernel [s].
    steps : int
        RK4 steps so far; ``sim_time_s`` their simulated time [s].
    sim_time_s : float
    dt_s, sample_rate_hz : float
        Step [s] and output sample rate [Hz].
    states_emitted, risks_emitted : int
        VibrationStates and SquealRisks handed to the driver (what it publishes).
    states_untaken : int
        VibrationStates that fell due in steps whose driver had no taker for them
        (``Engine.advance(now_ns, states=False)``: not assembled).
    speed, force : float
        Held sliding speed [m/s] and brake force [N].
    state : tuple of float
        (X, Y, X', Y') [m, m, m/s, m/s], summed over the modes.
    summary : (float, float, float)
        Ydot peak [m/s], RMS [m/s], dominant frequency [Hz] of the window (of the sum).
    assessment : RiskAssessment
        The bank's.
    op : OperatingPoint or None
        The most unstable mode's.
    critical_speed : float
        The bank's (the highest mode's) [m/s].
    thresholds : RiskThresholds
    level_changes : int
    inputs : tuple of InputStats
        Pressure, wheel.
    mode_names : tuple of str
    mode_states : tuple of tuple of float
        Each mode's (X, Y, X', Y').
    mode_summaries : tuple of (float, float, float)
        Each mode's window summary.
    modes : tuple of ModeRisk
        Each mode's assessment, operating point and critical speed.
    mode_dt_s : tuple of float
        Each mode's step [s].
    """

    now_ns: int
    sim_ns: int
    integrated_s: float
    skipped_s: float
    overruns: int
    capped_ticks: int
    clock_jumps: int
    divergences: int
    nonfinite_skipped: int
    last_divergence: str
    step_wall_s: float
    steps: int
    sim_time_s: float
    dt_s: float
    sample_rate_hz: float
    states_emitted: int
    risks_emitted: int
    speed: float
    force: float
    state: tuple
    summary: tuple
    assessment: object
    op: object
    critical_speed: float
    thresholds: object
    level_changes: int
    inputs: tuple
    mode_names: tuple = ()
    mode_states: tuple = ()
    mode_summaries: tuple = ()
    modes: tuple = ()
    mode_dt_s: tuple = ()
    states_untaken: int = 0

    def input(self, topic):
        """InputStats of ``topic``."""
        return next(i for i in self.inputs if i.topic == topic)


@dataclass
class StateBlock:
    """The VibrationStates of one or many ticks as arrays (what :meth:`Engine.run` returns;
    :meth:`Engine.advance` hands them over as :meth:`tuples`).

    Attributes
    ----------
    stamps_ns : ndarray of int64, shape (m,)
        Simulated time of each state on the node clock [ns].
    tick : ndarray of int64, shape (m,)
        Index of the tick that emitted it.
    values : ndarray, shape (m, 11)
        The :data:`~brake_squeal.sim.messages.VIBRATION_FIELDS`.
    mode_values : ndarray, shape (m, 3, n_modes)
        The :data:`~brake_squeal.sim.messages.VIBRATION_MODE_FIELDS`.
    """

    stamps_ns: np.ndarray
    tick: np.ndarray
    values: np.ndarray
    mode_values: np.ndarray

    @classmethod
    def concatenate(cls, blocks, n_modes):
        """One block of ``blocks`` one after the other."""
        if not blocks:
            return cls(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 11)),
                       np.zeros((0, 3, n_modes)))
        return cls(*(np.concatenate([getattr(b, f) for b in blocks])
                     for f in ("stamps_ns", "tick", "values", "mode_values")))

    def tuples(self):
        """list of ``(stamp_ns, values, mode_values)``: the states as
        :attr:`TickOutputs.states <brake_squeal.sim.messages.TickOutputs>` holds them."""
        return [(ns, tuple(v), tuple(map(tuple, mv))) for ns, v, mv in
                zip(self.stamps_ns.tolist(), self.values.tolist(), self.mode_values.tolist())]


class _Change:
    """The context of one change of an engine's state (:meth:`_Snapshots._changing`): a plain
    ``__enter__``/``__exit__`` pair kept by the engine (two calls per change, where a
    generator-based context manager makes six: the node makes two changes per step)."""

    __slots__ = ("engine",)

    def __init__(self, engine):
        self.engine = engine

    def __enter__(self):
        e = self.engine
        e._writer = threading.get_ident()
        e._seq += 1

    def __exit__(self, *exc):
        e = self.engine
        e._seq += 1
        e._writer = None


#: A change inside a change of the same thread is part of it: nothing to mark.
_NESTED_CHANGE = contextlib.nullcontext()


class _Snapshots:
    """The part of :class:`Engine` that makes :meth:`stats` a consistent snapshot from any
    thread (a sequence count, odd while a change is in progress)."""

    def _changing(self):
        """Marks a change of the engine's state (half a step, a reconfiguration) for
        :meth:`stats` (``with self._changing():``; a change inside a change of the same
        thread is part of it)."""
        if self._writer == threading.get_ident():      # nested (configure inside a change)
            return _NESTED_CHANGE
        return self._change

    def stats(self, now_ns):
        """EngineStats at clock time ``now_ns`` [ns]: a consistent snapshot, from any thread.

        Read between two changes: a reader that finds half a step (:meth:`assess`,
        :meth:`advance`) or a reconfiguration in progress in another thread, or sees one
        start while it reads, reads again once it is over; the stepping thread never waits
        for a reader. Called from inside a change
        (its own thread), it reads the state as it is.

        Parameters
        ----------
        now_ns : int
            Clock time of the snapshot [ns].

        Returns
        -------
        EngineStats
        """
        if self._writer == threading.get_ident():
            return self._snapshot(now_ns)
        while True:
            seq = self._seq
            if seq & 1:
                time.sleep(0.0001)            # a tick in progress: typically < 1 ms
                continue
            try:
                snap = self._snapshot(now_ns)
            except Exception:                  # e.g. a dict changed size under the read
                if self._seq != seq:
                    continue
                raise
            if self._seq == seq:
                return snap

    def _snapshot(self, now_ns):
        r = self.risk
        if self._summary_stale:       # steps without states since the last summary: of now
            summary, mode_summaries = self.window.summaries(self.sample_rate_hz)
        else:
            summary, mode_summaries = self.summary, self.mode_summaries
        return EngineStats(
            now_ns=int(now_ns), sim_ns=self.sim_ns, integrated_s=self.integrated_s,
            skipped_s=self.skipped_s, overruns=self.overruns, capped_ticks=self.capped_ticks,
            clock_jumps=self.clock_jumps, divergences=self.divergences,
            nonfinite_skipped=self.nonfinite_skipped, last_divergence=self.last_divergence,
            step_wall_s=self.step_wall_s, steps=self.integrator.steps,
            sim_time_s=self.integrator.time_s, dt_s=self.integrator.dt,
            sample_rate_hz=self.sample_rate_hz, states_emitted=self.emitted_states,
            risks_emitted=r.emitted, speed=self.speed, force=self.force,
            state=tuple(float(v) for v in self.integrator.state.sum(axis=0)), summary=summary,
            assessment=r.assessment, op=r.op, critical_speed=r.critical_speed,
            thresholds=r.thresholds, level_changes=r.level_changes,
            inputs=tuple(InputStats(i.topic, i.received, i.accepted, i.rejected_total,
                                    dict(i.rejected), i.last_reject, i.queue_full,
                                    i.stamp_resyncs, i.value, i.last_accept_ns)
                         for i in self.inputs),
            mode_names=self.bank.names,
            mode_states=tuple(tuple(float(v) for v in row) for row in self.integrator.state),
            mode_summaries=tuple(mode_summaries), modes=r.modes,
            mode_dt_s=tuple(float(d) for d in self.integrator.mode_dts(self._dec)),
            states_untaken=self.untaken_states)


class _StateIntegration:
    """The part of :class:`Engine` that integrates the simulated time up to the clock (one
    kernel call per step, overruns skipped ahead and counted) and emits the decimated
    VibrationStates that fall due, with the window summaries."""

    def _rebase(self, now):
        """The first tick (or the first after :meth:`hold`), or a clock that jumped back by
        more than :data:`CLOCK_JUMP_NS`: the schedule starts again at ``now`` [ns]."""
        if self._origin_ns is None or now < self.sim_ns - CLOCK_JUMP_NS:
            if self._origin_ns is not None:
                self.clock_jumps += 1
                for inp in self.inputs:
                    inp.clock_jumped_back(now)
            self._origin_ns, self._steps, self._next_state_step = now, 0, 0.0
            self.sim_ns = now

    def _plan_steps(self, now):
        """The steps of one tick up to the clock ``now`` [ns] (after :meth:`_rebase`): more
        than ``max_lag`` behind skips ahead (an overrun), more than ``4 * block_period`` is
        capped, whole output samples only. Moves the step count on (the kernel runs after).

        Returns
        -------
        (int, int)
            The step count at the start of the block and its steps (0: nothing to do).
        """
        dt = self.integrator.dt
        target = int((now - self._origin_ns) * 1e-9 / dt)
        behind = target - self._steps
        if behind <= 0:
            return self._steps, 0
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
        n -= n % self._dec  # whole samples: the kernel's decimation phase stays 0 at block ends
        if n <= 0:
            return self._steps, 0
        steps0 = self._steps
        self._steps = steps0 + n
        self.integrated_s += n * dt
        self.sim_ns = self._origin_ns + int(round(self._steps * dt * 1e9))
        return steps0, n

    def _due_states(self, steps0, k, tick, due):
        """Append ``(tick, j, stamp_ns)`` to ``due`` for each VibrationState that falls due in
        the block from ``steps0`` to the step count: sample ``j`` of its ``k`` samples."""
        dec, dt, origin = self._dec, self.integrator.dt, self._origin_ns
        while self._next_state_step <= self._steps:
            j = max(0, math.ceil((self._next_state_step - steps0) / dec) - 1)
            if j < k:
                due.append((tick, j, origin + int(round((steps0 + (j + 1) * dec) * dt * 1e9))))
            self._next_state_step += self._state_steps

    def _plan_each(self, ticks_ns):
        """:meth:`_plan_steps` and :meth:`_due_states` of each tick in turn: (each tick's
        steps, the states due as :meth:`_due_states` appends them)."""
        steps, due = [], []
        for i, now in enumerate(ticks_ns):
            self._rebase(now)
            steps0, n = self._plan_steps(now)
            steps.append(n)
            if n:
                self._due_states(steps0, n // self._dec, i, due)
        return steps, due

    def _plan_ticks(self, ticks_ns):
        """:meth:`_plan_steps` and :meth:`_due_states` of many increasing ticks as array
        operations (``run``'s batches), or None where a tick would skip ahead (``max_lag``),
        be capped or start off the decimation grid: the caller then plans tick by tick.

        The same arithmetic, operation for operation (the step targets, the running step
        count, the states' sample index and stamp, the sums of integrated time and of the
        states' step counter in the same order), so the plan is the tick-by-tick one exactly.
        While the step count stays on the decimation grid a tick's steps are
        ``max(steps, dec * floor(target / dec)) - steps``: a running maximum.

        Returns
        -------
        (list of int, list of (int, int, int)) or None
            Each tick's steps, and the states due as :meth:`_due_states` appends them.
        """
        ticks = np.asarray(ticks_ns, dtype=np.int64)
        self._rebase(int(ticks[0]))            # the later ticks: increasing, no jump back
        dec, dt, origin, s0 = self._dec, self.integrator.dt, self._origin_ns, self._steps
        if s0 % dec or np.any(ticks[1:] <= ticks[:-1]):
            return None
        targets = ((ticks - origin) * 1e-9 / dt).astype(np.int64)
        after = np.maximum.accumulate(np.maximum(targets // dec * dec, s0))
        before = np.concatenate((np.array([s0], dtype=np.int64), after[:-1]))
        behind = targets - before
        if np.any(behind * dt > self.config.max_lag) or np.any(behind > self._cap_steps):
            return None
        n = after - before
        pos = np.flatnonzero(n)                # the ticks that integrate
        due = []
        if pos.size:
            ends, starts, counts = after[pos], before[pos], n[pos] // dec
            nxt, keys, last = self._next_state_step, [], int(ends[-1])
            while nxt <= last:
                keys.append(nxt)
                nxt += self._state_steps
            self._next_state_step = nxt
            if keys:
                key = np.array(keys)
                which = np.searchsorted(ends, key, side="left")   # the first tick reaching it
                first = starts[which]
                j = np.maximum(0, np.ceil((key - first) / dec).astype(np.int64) - 1)
                ok = j < counts[which]
                stamp = origin + np.rint((first + (j + 1) * dec) * dt * 1e9).astype(np.int64)
                due = list(zip(pos[which][ok].tolist(), j[ok].tolist(), stamp[ok].tolist()))
            self._steps = last
            for k in n[pos].tolist():
                self.integrated_s += k * dt
            self.sim_ns = origin + int(round(last * dt * 1e9))
        return n.tolist(), due

    def _integrate_ticks(self, ticks_ns, held, states=True):
        """Integrate up to each clock time ``ticks_ns[i]`` [ns] in turn with the inputs
        ``held[i]`` (speed [m/s], force [N]) held until then, and emit the states that fall
        due: the one integration path of :meth:`advance` (one tick) and :meth:`run`.

        The steps of every tick are planned first (:meth:`_plan_steps`), then integrated in
        one kernel call over segments of constant inputs (a divergence drops that tick's
        samples and restarts the diverged modes from rest, as a tick of its own would), then
        the window summaries fall due (refreshed once per ``summary_window``, over the window
        as it is at the end of the state's tick: one FFT call for all of them) and the
        states are assembled as arrays.

        Parameters
        ----------
        ticks_ns : sequence of int
        held : list of (float, float)
        states : bool
            Assemble the states that fall due (False: no summaries and no states, see
            :meth:`advance`).

        Returns
        -------
        StateBlock
        """
        dec, t0 = self._dec, time.perf_counter()
        plan = self._plan_ticks(ticks_ns) if len(ticks_ns) > 1 else None
        steps, due = plan if plan is not None else self._plan_each(ticks_ns)
        first = [0]                                        # each tick's first sample
        for n in steps:
            first.append(first[-1] + n // dec)
        if not first[-1]:       # no whole sample to integrate (an input step soon after a step)
            self.step_wall_s += time.perf_counter() - t0
            return StateBlock.concatenate((), self.bank.n_modes)
        samples, mus, valid = self._kernel_ticks(held, steps, first)
        if not all(valid):
            due = [d for d in due if valid[d[0]]]
        block = self._emit(samples, mus, first, valid, due, held, states)
        self.step_wall_s += time.perf_counter() - t0
        return block

    def _kernel_ticks(self, held, steps, first):
        """The kernel over the ticks' steps (one call; again after a divergence): samples
        (K, n_modes, 4), mu (K, n_modes) and which ticks kept theirs (list of bool)."""
        total = first[-1]
        if self._batch_out.shape[0] < total:
            self._batch_out = np.empty((total, self.bank.n_modes, 4))
            self._batch_mu = np.empty((total, self.bank.n_modes))
        out, out_mu = self._batch_out[:total], self._batch_mu[:total]
        valid = [True] * len(steps)
        start = 0
        while True:
            ticks = [i for i in range(start, len(steps)) if steps[i]]
            if not ticks:
                return out, out_mu, valid
            a = first[ticks[0]]
            if len(ticks) == 1:              # one tick (the node's): no arrays to build
                seg_v, seg_f, seg_n = self._one_segment
                seg_v[0], seg_f[0] = held[ticks[0]]
                seg_n[0] = steps[ticks[0]]
            else:
                seg_v = np.array([held[i][0] for i in ticks])
                seg_f = np.array([held[i][1] for i in ticks])
                seg_n = np.array([steps[i] for i in ticks], dtype=np.int64)
            try:
                self.integrator.advance_segments(seg_v, seg_f, seg_n, self._dec, out[a:], out_mu[a:])
                return out, out_mu, valid
            except DivergenceError as exc:
                # the tick whose sample failed: the first whose samples end beyond those written
                got = a + exc.result[0].shape[0]
                bad = next(i for i in ticks if first[i + 1] > got or i == ticks[-1])
                valid[bad] = False
                self._diverged(exc)
                start = bad + 1

    def _diverged(self, exc):
        """Count a divergence; the mode that diverged (or every mode) restarts from rest."""
        self.divergences += 1
        mode = getattr(exc, "mode", None)
        if self.bank.n_modes > 1 and mode is not None:
            self.last_divergence = f"mode {self.bank.names[mode]}: {exc}"
            self.integrator.state[mode] = 0.0   # that mode restarts from rest
        else:
            self.last_divergence = str(exc)
            self.integrator.state[:] = 0.0   # restart from rest; the state is never published non-finite

    def _emit(self, states, mus, first, valid, due, held, wanted=True):
        """The StateBlock of the ``due`` states ``(tick, j, ns)`` from the samples of the
        ``valid`` ticks (pushed into the window), with the window summaries that fall due;
        not ``wanted`` (no taker for the states): the samples are pushed, the states counted
        as untaken, and no summary or state is computed."""
        n_modes, count0 = self.bank.n_modes, self.window.count
        if all(valid):                        # valid samples up to each tick's end
            pushed, keep = first[1:], None
        else:
            pushed, kept = [], 0
            for i, ok in enumerate(valid):
                if ok:
                    kept += first[i + 1] - first[i]
                pushed.append(kept)
            keep = np.repeat(valid, np.diff(first))
        if not wanted:                        # the window takes the samples only
            self.window.push_states(states, keep)
            self.untaken_states += len(due)
            self._summary_stale = True
            self._next_summary_ns = 0         # the next assembled state summarises afresh
            return StateBlock.concatenate((), n_modes)
        summary_ends, latest, window = [], [], int(1e9 * self.config.summary_window)
        for tick, _j, ns in due:
            if ns >= self._next_summary_ns:
                # the window summaries are refreshed once per window, not per message
                summary_ends.append(pushed[tick])
                self._next_summary_ns = ns + window
            latest.append(len(summary_ends))
        if summary_ends:
            y = self.window.rows(states, keep)
            summ = self.window.summaries_at(y, summary_ends, self.sample_rate_hz)
            total = np.empty((len(summary_ends) + 1, 3))
            modes = np.empty((len(summary_ends) + 1, n_modes, 3))
            total[0], modes[0] = self._summary_arrays
            total[1:] = summ[:, 0]
            modes[1:] = summ[:, 1:] if n_modes > 1 else summ[:, :1]
            self.summary = tuple(total[-1].tolist())
            self._summary_stale = False
            self.mode_summaries = tuple(tuple(r) for r in modes[-1].tolist())
            self._summary_arrays = (total[-1].copy(), modes[-1].copy())
        else:                                 # the summaries held before, for every state
            total, modes = self._summary_arrays
        self.window.push_states(states, keep)
        if not summary_ends:                  # one row of summaries for every state (latest: 0)
            total, modes = total[None], modes[None]
        rows = [(t, first[t] + j, ns, pushed[t], lat) for (t, j, ns), lat in zip(due, latest)]
        d = np.array(rows, dtype=np.int64).reshape(-1, 5)
        values, mode_values, finite, n_ok = state_kernels.assemble(
            states, mus, d, np.array(held, dtype=float).reshape(-1, 2), self.window.size, count0,
            self.sample_rate_hz, total, modes)
        if n_ok == len(due):
            block = StateBlock(d[:, 2], d[:, 0], values, mode_values)
        else:                                 # states with a non-finite value are left out
            block = StateBlock(d[finite, 2], d[finite, 0], values[finite], mode_values[finite])
        self.nonfinite_skipped += len(due) - block.stamps_ns.size
        self.emitted_states += block.stamps_ns.size
        return block


class Engine(_StateIntegration, _Snapshots):
    """Simulation engine of ``brake_squeal_node`` (see the module docstring).

    Parameters
    ----------
    bank : Bank or ModelParams
        The modes (a ModelParams is a bank of one).
    config : NodeConfig
    pressure_topic, wheel_topic : str
        Resolved input topic names (diagnostics, reasons).
    decoders : mapping of str to callable, optional
        Full decoders ``raw -> message`` by input key (``pressure``, ``wheel``)
        for payloads the CDR fast path does not take.
    """

    def __init__(self, bank, config, pressure_topic=resolve("pressure"),
                 wheel_topic=resolve("wheel"), decoders=None):
        bank = Bank.of(bank)
        decoders = decoders or {}
        self.in_pressure = PressureInput(pressure_topic, decoders.get("pressure"))
        self.in_wheel = WheelInput(wheel_topic, decoders.get("wheel"))
        self.inputs = (self.in_pressure, self.in_wheel)
        #: The input tracks by topic key (``pressure``, ``wheel``).
        self.tracks = {"pressure": self.in_pressure, "wheel": self.in_wheel}
        self.bank, self.config = bank, config
        self.speed = 0.0
        self.force = bank.shared.F_brake
        self._origin_ns = None
        self._steps = 0
        self._next_state_step = 0.0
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
        self.emitted_states = 0
        self.untaken_states = 0
        self.summary = (0.0, 0.0, 0.0)
        self.mode_summaries = ((0.0, 0.0, 0.0),) * bank.n_modes
        self._summary_arrays = (np.zeros(3), np.zeros((bank.n_modes, 3)))   # the two as arrays
        self._next_summary_ns = 0
        self._summary_stale = False   # samples pushed without a summary (untaken states)
        self.window = None
        self.risk = None
        #: The latest risk reports (RiskReport), appended as they are made, for a consumer on
        #: another thread (the node's measured side compares its frames with them); bounded.
        self.reports = deque(maxlen=REPORTS_KEPT)
        # a sequence count, odd while a half step (or configure) changes the engine: stats()
        # from another thread reads between two changes without the stepping thread waiting
        self._seq = 0
        self._writer = None
        self._change = _Change(self)
        self._assessed_inputs = None    # (speed, force) taken by assess, held from advance on
        self.configure(bank, config, first=True)

    # ------------------------------------------------------------ set-up
    def configure(self, bank, config, first=False):
        """(Re)build everything derived from the parameters (between steps only).

        Parameters
        ----------
        bank : Bank or ModelParams
            Same mode names as at start (the number of modes is fixed).
        config : NodeConfig
        first : bool
            Initial set-up.
        """
        with self._changing():
            self._configure(Bank.of(bank), config, first)

    def _configure(self, bank, config, first):
        model_changed = first or bank != self.bank
        if first:
            self.integrator = BankIntegrator(bank, config.steps_per_period, method=config.integrator)
        else:
            dt_old = self.integrator.dt
            if (model_changed or config.steps_per_period != self.config.steps_per_period
                    or config.integrator != self.config.integrator):
                self.integrator.set_params(bank, config.steps_per_period, config.integrator)
            if self.integrator.dt != dt_old and self._origin_ns is not None:
                self._origin_ns = self.sim_ns        # re-base the step count on the new dt
                self._steps = 0
                self._next_state_step = 0.0
        if model_changed:
            # the production Hopf point (the closed form when undamped, else compiled)
            self.hopfs = tuple(assessment.hopf_point(p, assessment.HOPF_MU_MAX) for p in bank.modes)
        if self.risk is None:
            self.risk = RiskMonitor(bank, config, self.hopfs)
        else:
            self.risk.configure(bank, config, self.hopfs, model_changed)
        self.bank, self.config = bank, config
        dt = self.integrator.dt
        self._dec = max(1, int(round(config.steps_per_period / SAMPLES_PER_PERIOD)))
        self.sample_rate_hz = 1.0 / (self._dec * dt)
        self._cap_steps = max(1, int(4 * config.block_period / dt))
        self._block_steps = max(1, int(config.block_period / dt))
        self._state_steps = 1.0 / (config.state_rate_hz * dt)
        m = self._cap_steps // self._dec + 2
        n_modes = bank.n_modes
        if first or self._out.shape[0] < m:
            self._out, self._out_mu = np.empty((m, n_modes, 4)), np.empty((m, n_modes))
        if first:
            self._batch_out, self._batch_mu = self._out, self._out_mu
            # the kernel's segment arrays of a one-tick call (speed [m/s], force [N], steps)
            self._one_segment = (np.zeros(1), np.zeros(1), np.zeros(1, dtype=np.int64))
        w = max(8, int(round(config.summary_window * self.sample_rate_hz)))
        if self.window is None or w != self.window.size:
            self.window = YdotWindow(w, n_modes)

    def warm_up(self):
        """Load the compiled kernels (integration, window summary, linearisation, critical
        speeds) before the first tick, not in it."""
        self.integrator.advance(2 * self._dec, 2.5, 100.0, self._dec, self._out, self._out_mu)
        self.window.warm_up()
        state_kernels.warm_up(self.bank.n_modes)
        self.integrator.state[:] = 0.0
        self.risk.linearisation.operating_points(2.5, 100.0)
        self.risk.linearisation.critical_speeds(100.0, self.config.thresholds.squeal_on)

    def hold(self):
        """The driver stops ticking for a while and resumes later (a managed node's inactive
        state): the next tick re-bases the schedule on its clock as the first tick does,
        instead of catching up or skipping ahead (no overrun, no clock jump, nothing
        integrated for the pause). The state, the held inputs, the risk and the counters are
        kept."""
        with self._changing():
            self._origin_ns = None

    @property
    def params(self):
        """ModelParams: the bank's shared parameters (its first mode)."""
        return self.bank.shared

    # ------------------------------------------------------------ the step
    def assess(self, now_ns, samples=()):
        """The first half of a step at clock time ``now_ns``: take the samples and assess.

        Steps 1 to 4 of the module docstring: the samples are decoded, checked and
        counted, and the risk is assessed at the new inputs (at once when an input moved,
        and the periodic assessment when due). Nothing is integrated: the new inputs are
        held only from :meth:`advance` on, which the driver calls next (after publishing
        what this returns, so the risk goes out before the kernel runs). Each half is one
        change for :meth:`stats`: a snapshot taken between them shows the step's samples
        taken and assessed, not yet integrated.

        Parameters
        ----------
        now_ns : int
            Node clock [ns] (wall or simulated time); ``<= 0`` does nothing
            (a simulated clock that has not started: :meth:`advance` does nothing either).
        samples : iterable of (str, bytes)
            ``(input key, serialized CDR payload)`` taken since the last step,
            in arrival order; keys ``pressure`` and ``wheel``.

        Returns
        -------
        TickOutputs
            The risk reports and squeal-flag changes of this step, ``accepted`` set; no
            states.
        """
        out = TickOutputs()
        if now_ns <= 0:
            return out
        with self._changing():
            self._assess(now_ns, samples, out)
        return out

    def _assess(self, now_ns, samples, out):
        self._rebase(now_ns)
        config, accepted = self.config, 0
        speed, force = self.speed, self.force
        for key, raw in samples:
            track = self.tracks[key]
            if track.take(raw, now_ns, config):
                accepted += 1
                speed, force = self._holding(track, track.value, speed, force)
        self._assessed(now_ns, accepted, speed, force, out)

    def _assess_runs(self, now_ns, runs, i, out):
        """:meth:`_assess` of tick ``i`` of :meth:`run` from its :meth:`_accepted_runs`:
        every sample accepted, each input holding its last."""
        self._rebase(now_ns)
        accepted = 0
        speed, force = self.speed, self.force
        for track, counts, values, stamps in runs:
            c = counts[i]
            if c:
                track.hold_run(c, values[i], stamps[i], now_ns)
                accepted += c
                speed, force = self._holding(track, values[i], speed, force)
        self._assessed(now_ns, accepted, speed, force, out)

    def _holding(self, track, value, speed, force):
        """(speed [m/s], force [N]) once ``track`` holds ``value``: a pressure [Pa] sets the
        brake force, a wheel speed [rad/s] the sliding speed."""
        if track is self.in_pressure:
            return speed, track.model_value(value, self.config)
        return track.model_value(value, self.config), force

    def _accepted_runs(self, samples, ends):
        """When every sample of a :meth:`run` would be accepted (``InputTrack.all_accepted``
        of each input's samples), per input its track and, per tick, how many of its
        samples the tick takes, the last one's value and stamp (lists, length n ticks);
        else None (the ticks take their samples one by one)."""
        keys = [k for k, _raw in samples]
        if not keys or not set(keys) <= self.tracks.keys():
            return None
        ends = np.asarray(ends, dtype=np.int64)
        runs = []
        for key in sorted(set(keys)):
            track = self.tracks[key]
            pos = np.flatnonzero(np.array([k == key for k in keys]))
            got = track.all_accepted([samples[j][1] for j in pos], self.config)
            if got is None:
                return None
            stamps, values = got
            upto = np.searchsorted(pos, ends)               # samples of the input before each end
            last = np.maximum(upto - 1, 0)
            runs.append((track, np.diff(upto, prepend=0).tolist(), values[last].tolist(),
                         stamps[last].tolist()))
        return runs

    def _assessed(self, now_ns, accepted, speed, force, out):
        """The assessment of a tick that took ``accepted`` samples and holds ``speed`` [m/s]
        and ``force`` [N] (the end of :meth:`_assess`)."""
        out.accepted = accepted
        risk = self.risk
        if accepted:
            risk.on_inputs(now_ns, speed, force, self.stale_reason, out)
        risk.on_tick(now_ns, speed, force, self.stale_reason, out)
        if out.risks:
            self.reports.extend(out.risks)
        self._assessed_inputs = (speed, force)

    def advance(self, now_ns, states=True):
        """The second half of a step: integrate up to ``now_ns``, then hold the new inputs.

        Step 5 of the module docstring: the simulated time is integrated up to the clock
        ``now_ns`` with the inputs held until now, and the VibrationStates that fall due
        are returned; then the inputs :meth:`assess` took are held. Call it after
        :meth:`assess` with the same ``now_ns``.

        Parameters
        ----------
        now_ns : int
            Node clock [ns], as given to :meth:`assess`; ``<= 0`` does nothing.
        states : bool
            Assemble the states that fall due. False, for a driver with no taker for them
            (the node when its state topic has no subscriber and nothing records): the
            integration and the window are the same, the window summaries and the states
            are not computed, and those states are counted (``states_untaken``); the next
            assembled state has a fresh summary, and :meth:`stats` summarises the window as
            it is meanwhile.

        Returns
        -------
        TickOutputs
            The states of this step (no risk reports, no flag changes).
        """
        out = TickOutputs()
        if now_ns <= 0:
            return out
        with self._changing():
            # with the inputs held until now
            block = self._integrate_ticks((now_ns,), [(self.speed, self.force)], states)
            self._hold_assessed()
        out.states = block.tuples()
        return out

    def _hold_assessed(self):
        """Hold the inputs the last :meth:`assess` took."""
        if self._assessed_inputs is not None:
            self.speed, self.force = self._assessed_inputs
            self._assessed_inputs = None

    def tick(self, now_ns, samples=()):
        """One whole step at clock time ``now_ns``: :meth:`assess` then :meth:`advance`.

        For drivers that publish nothing in between (``resimulate``, the tests): the
        outputs of both halves in one :class:`~brake_squeal.sim.messages.TickOutputs`.

        Parameters
        ----------
        now_ns : int
            Node clock [ns]; ``<= 0`` does nothing.
        samples : iterable of (str, bytes)
            As for :meth:`assess`.

        Returns
        -------
        TickOutputs
            States, risk reports and squeal-flag changes due in this step.
        """
        out = self.assess(now_ns, samples)
        out.states = self.advance(now_ns).states
        return out

    def run(self, ticks_ns, samples, ends):
        """Many whole steps in one go, for a driver with no clock to wait for (``resimulate``).

        The outputs are those of :meth:`tick` at each ``ticks_ns[i]`` in turn, taking
        ``samples[ends[i-1]:ends[i]]`` (from 0 for the first), message for message; the
        work is batched: the samples are taken and assessed tick by tick (the assessment
        needs the inputs only; when every sample would be accepted, as in a clean
        recording, each input's samples are decoded and checked in one pass,
        :meth:`_accepted_runs`, and each tick holds its last), then the simulated time of all the ticks is integrated in
        one kernel call over the stretches of held inputs, and the window summaries and the
        states of all the ticks are computed together (:meth:`_integrate_ticks`, the
        integration of :meth:`advance` as well). Clock times that do not increase (or a
        clock that jumped back) are stepped one tick at a time, with the same outputs.

        Parameters
        ----------
        ticks_ns : sequence of int
            Node clock of each step [ns] (> 0).
        samples : sequence of (str, bytes)
            As for :meth:`assess`, all the steps' in order.
        ends : sequence of int
            End of each step's samples in ``samples``.

        Returns
        -------
        (list of TickOutputs, StateBlock)
            Each step's risk reports and flag changes (``states`` empty) and the states of
            all the steps (``tick`` says whose).
        """
        ticks = [int(t) for t in ticks_ns]
        n = len(ticks)
        held, outs = [], []
        batch = n > 0 and ticks[0] > 0 and all(b > a for a, b in zip(ticks, ticks[1:])) and (
            self._origin_ns is None or ticks[0] >= self.sim_ns - CLOCK_JUMP_NS)
        blocks, a = [], 0
        runs = self._accepted_runs(samples, ends) if batch else None
        with self._changing():
            for i, now in enumerate(ticks):
                held.append((self.speed, self.force))
                out = TickOutputs()
                if runs is not None:                # every sample accepted: in one pass
                    self._assess_runs(now, runs, i, out)
                elif now > 0:                       # assess (what assess does, in this change)
                    self._assess(now, samples[a:ends[i]], out)
                outs.append(out)
                a = ends[i]
                if not batch and now > 0:          # one tick at a time: assess, then advance
                    block = self._integrate_ticks((now,), held[i:i + 1])
                    block.tick[:] = i
                    blocks.append(block)
                self._hold_assessed()
            if batch:
                return outs, self._integrate_ticks(ticks, held)
        return outs, StateBlock.concatenate(blocks, self.bank.n_modes)

    def count_queue_full(self, key):
        """The driver found the subscription queue of input ``key`` (``pressure``, ``wheel``)
        full when it took the samples (samples may have been lost before they were taken)."""
        with self._changing():
            self.tracks[key].queue_full += 1

    def moves(self, samples):
        """Whether taking ``samples`` now would assess the risk at once (step 3 of
        :meth:`assess`): a sample that moves the held speed or force by more than the risk
        steps since the last assessment, or any sample while the risk is STALE.

        Read-only (nothing is counted, held or assessed): a driver woken per input arrival
        steps at once when this is True and otherwise leaves the samples for its next
        periodic step. Samples are decoded with the fast path only
        (:meth:`~brake_squeal.sim.inputs.InputTrack.peek`); one it does not take counts as
        moving (the step decides). A sample the step would reject may count as moving too:
        the only cost is a step earlier than the periodic one.

        Parameters
        ----------
        samples : iterable of (str, bytes)
            As for :meth:`assess`.

        Returns
        -------
        bool
        """
        risk, config = self.risk, self.config
        if risk.assessment.level is RiskLevel.STALE:
            return any(True for _ in samples)
        speed, force, moved = self.speed, self.force, risk.schedule.moved
        for key, raw in samples:
            track = self.tracks[key]
            try:
                value = track.peek(raw, config)
            except CdrError:
                return True
            if value is None:
                continue
            speed, force = self._holding(track, value, speed, force)
            if moved(speed, force):
                return True
        return False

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

