"""The node's real-time thread: wait, take, step, emit.

Owns: the mixin :class:`TickLoop` of :class:`~brake_squeal.ros.node_core.NodeCore` (the
thread's start and stop, the one loop, taking the queued input samples, one engine step
through :func:`brake_squeal.sim.outputs.step`, publishing and recording its messages,
and the loop's own counters).

Real-time design. rclpy's executor costs a few hundred microseconds of Python per
wake-up on small machines (measured: ~400 us on a 2-core VM), far too much for
2 x 1 kHz input callbacks plus a 1 kHz state stream within 30 % of a core. The hot path
therefore runs in one dedicated thread, one loop (:meth:`TickLoop._run`): it waits in an
rcl wait set until the next step, every ``block_period`` (2 ms, wall-clock paced), takes
the queued input samples directly from the two subscriptions as serialized CDR (no
executor callbacks) and steps the engine with ``node.get_clock()`` (wall or /clock with
use_sim_time). The engine assesses the new inputs before it integrates
(``Engine.assess``, then ``Engine.advance``): the thread publishes the risk and a
squeal-flag change as soon as they are known, then the states (raw CDR from the same
packers ``resimulate`` uses, when they match this RMW), and records the step's inputs and
then its messages in the file order ``resimulate`` writes. By default (wake on input) the
thread also waits on the two subscriptions: it takes each input as it arrives (only from
the subscriptions the wait set found ready) and steps at once when it moves the risk
(``Engine.moves``), so the latency loses the wait for the next step; a periodic step due
within half a period is taken at such a wake-up, so input wake-ups replace timer
wake-ups. ``--periodic`` waits on the timer only (a step per ``block_period``). The
thread holds the rcl handles it uses for its lifetime and publishes on the rcl
publishers directly (no per-message handle context or type check). The 1 kHz state stream is
handed to DDS only while it has a subscriber (volatile: a later subscriber would not get
the earlier states anyway), and not even assembled when no recording takes it either. The regular executor (main thread) keeps the parameter
services, /clock and the diagnostics timer, so neither side blocks the other.

May import: ``ros.rcl_adapter``, ``sim.outputs``, ``sim.topics``; the standard library
(``ctypes`` for the thread's OS name, ``gc``).
"""

import contextlib
import ctypes
import ctypes.util
import gc
import sys
import threading
import time
from dataclasses import dataclass, field

from brake_squeal.ros import rcl_adapter
from brake_squeal.sim.outputs import RAW_PACKERS, step
from brake_squeal.sim.topics import INPUT_DEPTH, TOPICS

__all__ = ["TickLoop"]


@dataclass
class _Schedule:
    """The loop's schedule between two passes.

    Attributes
    ----------
    next_tick : float
        When the next periodic step is due (``time.monotonic()`` [s]).
    live : bool
        The node clock has started (a simulated clock may not have yet).
    waiting : list of (str, bytes)
        Samples taken at input wake-ups and not yet stepped (for the next step).
    """

    next_tick: float
    live: bool
    waiting: list = field(default_factory=list)


def _name_os_thread(name):
    """Give the calling thread ``name`` in the OS too (Linux ``prctl(PR_SET_NAME)``; Python
    names only its own thread object), so per-thread tools show the real-time thread."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
            libc.prctl(15, name.encode()[:15], 0, 0, 0)      # PR_SET_NAME
        except (OSError, AttributeError):
            pass


def _one():
    return 1


class TickLoop:
    """Mixin: the real-time thread (see the module docstring).

    Uses the node's :attr:`engine`, :attr:`config`, :attr:`recorder`, ``topics``, the
    output publishers ``_pubs`` and the input subscriptions ``_inputs`` (``(key, handle)``
    with ``_msg_types[key]`` their classes), and :meth:`_apply_pending`.
    """

    #: Wake the real-time thread per input arrival (the default); False: ``--periodic``.
    wake_on_input = True
    #: The thread's name, also the OS's (``top -H``, ``/proc/<pid>/task/*/comm``; 15 bytes).
    _thread_name = "brake_squeal_rt"

    def _init_loop(self):
        """The thread's state before any set-up."""
        self._running = False
        self._thread = None
        self._wake = None               # guard condition that ends the thread's wait
        self._clock_handle = self.get_clock().handle
        self._state_subscribers = _one   # the state topic's subscriber count (set by _run)
        self.last_tick_mono = time.monotonic()

    def _reset_loop_counters(self):
        """The loop's counters (read by the diagnostics), zero (at set-up)."""
        self.loop_errors = 0
        self.last_loop_error = ""
        self.ticks = 0
        self.published = {"vibration": 0, "risk": 0, "squeal": 0, "measured": 0}
        self.states_unsubscribed = 0
        self._states_heard = True
        self.tick_wall_max_s = 0.0
        self.tick_wall_sum_s = 0.0
        self.last_tick_mono = time.monotonic()

    # ------------------------------------------------------------ start and stop
    def start(self):
        """Start the real-time thread.

        What the process built so far (modules, compiled kernels, the engine) is collected
        once and frozen out of the cyclic collector (``gc.freeze``): a full collection then
        scans only what came after, instead of stopping every thread for ~40-80 ms (measured
        at start-up on this VM) while it walks ~150,000 objects."""
        if self._thread is None:
            gc.collect()
            gc.freeze()
            self._running = True
            if self._wake is None:
                self._wake = rcl_adapter.guard_condition(self.context)
            self._thread = threading.Thread(target=self._run, name=self._thread_name, daemon=True)
            self._thread.start()

    def _on_context_shutdown(self):
        self._running = False
        self._wake_thread()

    def _wake_thread(self):
        """Wake the real-time thread from its wait (to stop)."""
        rcl_adapter.trigger(self._wake)

    def stop(self):
        """Stop and join the real-time thread."""
        self._running = False
        self._wake_thread()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    # ------------------------------------------------------------ the loop
    def _run(self):
        """The one loop of the thread, until :meth:`stop` or the context's shutdown.

        Each pass (:meth:`_pass`) waits in an rcl wait set until the next periodic step
        (wall-clock pacing every block_period; the simulated time follows the node clock;
        stop() ends the wait through a guard condition) and steps. With wake_on_input the
        wait set also holds the two input subscriptions. A simulated clock that has not
        started: the inputs are not waited on (they wait for it, as steps do; checked at
        each periodic step). The loop survives any error (counted, logged).
        """
        _name_os_thread(self._thread_name)
        inputs = [h for _key, h in self._inputs]
        handles = inputs if self.wake_on_input else []
        ws = rcl_adapter.wait_set(len(handles), 1, self.context)
        schedule = _Schedule(next_tick=time.monotonic(),
                             live=self._clock_handle.get_now().nanoseconds > 0)
        raw = self._packers is RAW_PACKERS
        with contextlib.ExitStack() as keep:     # the handles stay valid while the thread uses them
            for h in (*inputs, *(p.handle for p in self._pubs.values()), self._wake,
                      self.context.handle):
                keep.enter_context(h)
            # publish straight on the rcl publishers (rclpy's Publisher.publish: a type check
            # and a handle context per message): raw CDR or message objects, per _packers
            self._publish = {key: (p.handle.publish_raw if raw else p.handle.publish)
                             for key, p in self._pubs.items()}
            # the state stream is skipped without subscribers only while it is volatile
            volatile = TOPICS["vibration"].qos.durability == "volatile"
            self._state_subscribers = (self._pubs["vibration"].handle.get_subscription_count
                                       if volatile else _one)
            while self._running:      # cleared by stop() and on context shutdown
                try:
                    if not self._pass(ws, handles, schedule):
                        break
                except Exception as exc:  # the loop must survive anything
                    if not self._loop_error(exc):
                        break
                    schedule.next_tick = time.monotonic()

    def _pass(self, ws, handles, schedule):
        """One pass of :meth:`_run`; False when the thread is to stop.

        Samples that arrive (wake_on_input) are taken at once: when they move the risk
        (Engine.moves) the thread steps at once (the risk of the new inputs is published
        before the integration up to their arrival); otherwise they wait for the periodic
        step, which is taken at that wake-up when it is due within half a block period, so
        that input wake-ups replace timer wake-ups instead of adding to them.
        """
        mono = time.monotonic()
        if schedule.next_tick > mono:
            ws.clear_entities()
            if schedule.live:
                for h in handles:
                    ws.add_subscription(h)
            ws.add_guard_condition(self._wake)
            ws.wait(int((schedule.next_tick - mono) * 1e9))
            if not self._running:
                return False
            new = self._take(ws) if handles and schedule.live else None
            if not new:
                return True           # the timeout: the periodic step
            schedule.waiting.extend(new)
            mono = time.monotonic()
            due = mono >= schedule.next_tick - 0.5 * self.config.block_period
            if not (due or self.engine.moves(new)):
                return True           # waiting for the periodic step
            samples, schedule.waiting = schedule.waiting, []
            self._tick(mono, samples, take=due)     # an input step (when due: the periodic one)
            if not due:
                return True
        else:
            samples, schedule.waiting = schedule.waiting, []
            self._tick(mono, samples)                    # the periodic step
        schedule.live = self._clock_handle.get_now().nanoseconds > 0
        schedule.next_tick += self.config.block_period
        if schedule.next_tick < mono:
            schedule.next_tick = mono + self.config.block_period
        return True

    def _loop_error(self, exc):
        """Count and log an error of the real-time loop; False when shutting down."""
        if not (self._running and self.context.ok()):
            return False   # shutting down: the context went away under a publish
        self.loop_errors += 1
        self.last_loop_error = f"{type(exc).__name__}: {exc}"
        if self.loop_errors < 5 or self.loop_errors % 1000 == 0:
            self.get_logger().error(f"real-time loop: {self.last_loop_error}")
        time.sleep(self.config.block_period)
        return True

    # ------------------------------------------------------------ one step
    def _take(self, ws=None):
        """The input payloads queued since the last take, as ``(key, raw)`` (the loop of
        :func:`~brake_squeal.ros.util.take_all`, inlined: it runs per step; the handles are
        held by :meth:`_run`); a queue found full is counted by the engine.

        With the wait set ``ws`` just waited on (an input wake-up): one sample from each
        subscription it found ready (``is_ready``: no take of an idle input, and no empty
        take to find a queue drained). A queue holding more stays ready, so the next wait
        returns at once; the periodic step drains the queues (and counts a full one)."""
        samples = []
        append = samples.append
        types = self._msg_types
        if ws is not None:
            for i, (key, handle) in enumerate(self._inputs):
                if ws.is_ready("subscription", i):
                    r = handle.take_message(types[key], True)
                    if r is not None:
                        append((key, r[0]))
            return samples
        for key, handle in self._inputs:
            typ, k = types[key], 0
            take = handle.take_message
            while k < 4 * INPUT_DEPTH:
                r = take(typ, True)
                if r is None:
                    break
                append((key, r[0]))
                k += 1
            if k >= INPUT_DEPTH:
                self.engine.count_queue_full(key)
        return samples

    def _tick(self, mono, taken=(), take=True):
        """One engine step with the samples ``taken`` earlier and, with ``take``, those
        queued now: the inputs recorded, the step's messages published (risk first) and
        recorded (:meth:`_record`)."""
        t0 = time.perf_counter()
        self._apply_pending()
        clock = self._clock_handle.get_now        # node clock [ns] (sim time aware), no Time object
        if clock().nanoseconds > 0:
            samples = self._take() if take else []
            if taken:
                samples = taken + samples
            # the step's time is read after the queues are drained, so no sample counts as
            # accepted (its age, the input timeout) before it arrived
            now = clock().nanoseconds
            self._states_heard = heard = self._state_subscribers() > 0
            rec = self.recorder
            if rec is not None:
                for key, raw in samples:
                    rec.write(self.topics[key], raw, now)
            # states no one takes (no subscriber, no recording) are not even assembled
            self._record(step(self.engine, now, samples, self._emit, self._packers,
                              states=heard or rec is not None))
        dtw = time.perf_counter() - t0
        self.ticks += 1
        self.tick_wall_sum_s += dtw
        if dtw > self.tick_wall_max_s:
            self.tick_wall_max_s = dtw
        self.last_tick_mono = mono

    def _emit(self, message):
        """Publish one :class:`~brake_squeal.sim.outputs.OutputMessage` of a step (its CDR:
        from the raw packers when they match this RMW, else rclpy's serialisation of a
        message object: ``_packers``).

        The 1 kHz state stream is handed to DDS only while it has a subscriber (checked at
        each step): its QoS is volatile, so a subscriber that matches later would not get
        the earlier states anyway, and with none DDS would only queue and drop them. The
        states are still counted as put out and recorded (``states_unsubscribed`` counts
        those no subscriber was there for); when neither a subscriber nor a recording takes
        them, the step does not assemble them at all (``Engine.advance(now, states=False)``,
        counted in the engine's ``states_untaken``)."""
        key = message.key
        if key != "vibration" or self._states_heard:
            self._publish[key](message.data)
        else:
            self.states_unsubscribed += 1
        self.published[key] += 1

    def _record(self, messages):
        """Record a step's messages in the file order :func:`~brake_squeal.sim.outputs.step`
        gives."""
        rec = self.recorder
        if rec is not None:
            topics = self.topics
            for message in messages:
                rec.write(topics[message.key], message.data, message.stamp_ns)
