"""The one output path of the engine: a step's outputs as CDR messages, in one order.

Owns: :class:`OutputMessage` (``(topic key, stamp_ns, CDR bytes)``), :class:`Packers`
(the serialisers of the three output kinds; :data:`RAW_PACKERS` are the struct packers
of :mod:`brake_squeal.sim.cdr`), :func:`encode` (a
:class:`~brake_squeal.sim.messages.TickOutputs` to messages: the VibrationStates, then
the SquealRisks, then the squeal-flag changes) and :func:`step` (one engine step as
every driver takes it: assess, hand over the risk messages, advance, hand over the
state messages; returns the step's messages in file order) and :func:`run` (many steps at
once for a driver with no clock, :meth:`Engine.run <brake_squeal.sim.engine.Engine.run>`: the
same messages per step, the states packed in bulk by :func:`~brake_squeal.sim.cdr.pack_states`).

Every driver goes through :func:`step`: the node publishes each message as it is handed
over and records the returned list, ``resimulate`` writes the lists :func:`run` returns. The
messages are encoded once, and the file order of a step's outputs is the same in a
node's recording and in a re-simulation: the states (stamped at or before the step's
clock time), then the risk reports and the flag changes (stamped at it), i.e. stamp
order; the publish order puts the risk first (it is known before the kernel runs).

May import: ``sim.cdr``; no ROS, no MCAP.
"""

from typing import Callable, NamedTuple

from brake_squeal.sim.cdr import pack_bool, pack_risk, pack_state, pack_states

__all__ = ["OutputMessage", "Packers", "RAW_PACKERS", "encode", "step", "run"]


class OutputMessage(NamedTuple):
    """One encoded output message.

    Attributes
    ----------
    key : str
        Topic key of :data:`brake_squeal.sim.topics.TOPICS` (``vibration``, ``risk``,
        ``squeal``).
    stamp_ns : int
        Its time on the node clock [ns] (the recording's log time).
    data : bytes
        Serialized CDR.
    """

    key: str
    stamp_ns: int
    data: bytes


class Packers(NamedTuple):
    """The serialisers of the output kinds (each returns CDR bytes).

    Attributes
    ----------
    state : callable
        ``state(stamp_ns, values, mode_values)``: a VibrationState.
    risk : callable
        ``risk(report)``: a SquealRisk of a :class:`~brake_squeal.sim.messages.RiskReport`.
    flag : callable
        ``flag(bool)``: a std_msgs/Bool.
    """

    state: Callable
    risk: Callable
    flag: Callable


#: The struct packers of :mod:`brake_squeal.sim.cdr` (what the node uses when they match
#: its RMW's serialisation, and what ``resimulate`` uses).
RAW_PACKERS = Packers(pack_state, pack_risk, pack_bool)


def encode(outputs, packers=RAW_PACKERS):
    """The messages of ``outputs``: states, then risk reports, then flag changes.

    Parameters
    ----------
    outputs : TickOutputs
    packers : Packers

    Returns
    -------
    list of OutputMessage
    """
    state, risk, flag = packers
    messages = [OutputMessage("vibration", ns, state(ns, values, mode_values))
                for ns, values, mode_values in outputs.states] if outputs.states else []
    if outputs.risks:                    # (most steps have none: no comprehension to run)
        messages += [OutputMessage("risk", report.stamp_ns, risk(report)) for report in outputs.risks]
    if outputs.squeal:
        messages += [OutputMessage("squeal", ns, flag(on)) for ns, on in outputs.squeal]
    return messages


def step(engine, now_ns, samples, emit=None, packers=RAW_PACKERS, states=True):
    """One step of ``engine`` at clock time ``now_ns``, with its outputs encoded.

    :meth:`Engine.assess <brake_squeal.sim.engine.Engine.assess>`, the risk messages handed
    to ``emit`` (before the kernel runs), :meth:`Engine.advance
    <brake_squeal.sim.engine.Engine.advance>`, the state messages handed to ``emit``.

    Parameters
    ----------
    engine : Engine
    now_ns : int
        Node clock [ns].
    samples : sequence of (str, bytes)
        Input payloads taken since the last step (see ``Engine.assess``).
    emit : callable, optional
        ``emit(message)`` per :class:`OutputMessage`, in publish order (the node
        publishes).
    packers : Packers
    states : bool
        False: the driver has no taker for the step's states (the node with no subscriber
        to them and no recording): they are not assembled (``Engine.advance``), so neither
        handed over nor returned.

    Returns
    -------
    list of OutputMessage
        The step's messages in file order (states, risks, flag changes).
    """
    risk = encode(engine.assess(now_ns, samples), packers)
    if emit is not None:
        for message in risk:
            emit(message)
    states = encode(engine.advance(now_ns, states), packers)
    if emit is not None:
        for message in states:
            emit(message)
    return states + risk


def run(engine, ticks_ns, samples, ends):
    """Many steps of ``engine`` in one go (:meth:`Engine.run
    <brake_squeal.sim.engine.Engine.run>`), with their outputs encoded: the messages
    :func:`step` returns at each ``ticks_ns[i]`` in turn (:data:`RAW_PACKERS`), message for
    message.

    Parameters
    ----------
    engine : Engine
    ticks_ns : sequence of int
        Node clock of each step [ns].
    samples : sequence of (str, bytes)
        All the steps' input payloads in order.
    ends : sequence of int
        End of each step's samples in ``samples``.

    Returns
    -------
    list of list of OutputMessage
        Each step's messages in file order (states, risks, flag changes).
    """
    outs, block = engine.run(ticks_ns, samples, ends)
    states = [OutputMessage("vibration", ns, d) for ns, d in
              zip(block.stamps_ns.tolist(), pack_states(block.stamps_ns, block.values,
                                                        block.mode_values))]
    owner = block.tick.tolist()
    messages, j = [], 0
    for i, out in enumerate(outs):
        k = j
        while k < len(owner) and owner[k] == i:
            k += 1
        messages.append(states[j:k] + encode(out) if out.risks or out.squeal else states[j:k])
        j = k
    return messages
