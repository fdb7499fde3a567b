"""The plain node ``brake_squeal_node``: set up and running from construction.

Owns: :class:`BrakeSquealNode` (an ``rclpy.node.Node`` with
:class:`~brake_squeal.ros.node_core.NodeCore`: parameters declared and read, set up,
locked when ``lock_parameters`` is true, the real-time thread started).

May import: rclpy, the core ``params``, ``ros.node_core``, ``sim.config``.
"""

from rclpy.node import Node
from rclpy.parameter import Parameter

from brake_squeal.params import NODE_NAME
from brake_squeal.ros.node_core import NodeCore
from brake_squeal.sim.config import coerce_value

__all__ = ["BrakeSquealNode"]


class BrakeSquealNode(NodeCore, Node):
    """The simulation node (see :mod:`brake_squeal.ros.node`): set up and running from
    construction; :meth:`destroy_node` is the teardown.

    Parameters
    ----------
    overrides : mapping of str to object, optional
        Initial parameter values (e.g. from ``--params-file``); ``--ros-args``
        values take effect as usual.
    start : bool
        Start the real-time thread.
    wake_on_input : bool
        Wake the real-time thread per input arrival and step at once when an input moves
        the risk (the default: input-to-risk latency without the wait for the next step);
        False (``--periodic``): a step per block_period only.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``namespace``, ...).

    Raises
    ------
    ParameterError
        Invalid initial parameters.
    """

    def __init__(self, overrides=None, start=True, wake_on_input=True, **kwargs):
        over = [Parameter(k, value=coerce_value(k, v)) for k, v in (overrides or {}).items()]
        Node.__init__(self, NODE_NAME, parameter_overrides=over, **kwargs)
        self._init_core()
        self.wake_on_input = bool(wake_on_input)
        self._declare_parameters()
        self.bank, self.config = self._read_parameters()
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._queue_parameters)
        self._setup()
        self._arm_lock()
        self.context.on_shutdown(self._on_context_shutdown)
        if start:
            self.start()
