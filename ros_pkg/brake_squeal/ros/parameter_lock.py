"""The parameter lock (``--lock-parameters``, parameter ``lock_parameters``).

Owns: the mixin :class:`ParameterLock` of :class:`~brake_squeal.ros.node_core.NodeCore`
(plain and managed node). Once the node is configured (the plain node at the end of its
start-up, the managed node at its first successful configure, and from then on until the
process ends: a cleanup does not lift it) every parameter set is refused with the reason
``parameters are locked`` (:data:`~brake_squeal.sim.health.LOCKED_REASON`) before any
other check, except the names in ``unlocked_parameters``; refusals are counted by name in
the "parameter lock" status (:meth:`ParameterLock._lock_stats`). rclpy gives a set no
caller identity, so the status cannot name who tried.

May import: rcl_interfaces, ``sim.health``.
"""

from rcl_interfaces.msg import SetParametersResult

from brake_squeal.sim import health

__all__ = ["ParameterLock"]


class ParameterLock:
    """Mixin: the parameter lock (see the module docstring); before rclpy's ``Node`` in the
    method order, so its ``set_parameters`` and ``set_parameters_atomically`` come first.
    Uses the node's :attr:`config` and logger."""

    def _init_lock(self):
        """The lock's state: armed once configured (:meth:`_arm_lock`), never lifted."""
        self._lock_active = False
        self._unlocked = frozenset()
        self.lock_refused = 0
        self.lock_refused_by_name = {}
        self.lock_last_refused = ""

    def _arm_lock(self):
        """Lock the parameters if ``lock_parameters`` is true (the node is configured now);
        once armed the lock holds until the process ends."""
        if self._lock_active or not self.config.lock_parameters:
            return
        self._unlocked = frozenset(self.config.unlocked_parameters)
        self._lock_active = True
        self.get_logger().info(
            f"parameters locked: every set is refused ('{health.LOCKED_REASON}')"
            + (f" except {', '.join(sorted(self._unlocked))}" if self._unlocked else ""))

    def _lock_refusal(self, params):
        """The lock's refusal of a set of ``params`` (counted per locked name), or None."""
        if not getattr(self, "_lock_active", False):    # (False before _init_lock too)
            return None
        names = [p.name for p in params if p.name not in self._unlocked]
        if not names:
            return None
        for name in names:
            self.lock_refused += 1
            self.lock_refused_by_name[name] = self.lock_refused_by_name.get(name, 0) + 1
        self.lock_last_refused = names[-1]
        self.get_logger().warning(f"parameter set refused (locked): {', '.join(names)} "
                                  f"({self.lock_refused} so far)", throttle_duration_sec=5.0)
        return SetParametersResult(successful=False, reason=health.LOCKED_REASON)

    def _lock_stats(self):
        """health.LockStats of the lock (the "parameter lock" status)."""
        return health.LockStats(
            enabled=bool(self.config.lock_parameters), active=self._lock_active,
            unlocked=tuple(sorted(self._unlocked or self.config.unlocked_parameters)),
            refused=self.lock_refused, refused_by_name=tuple(sorted(self.lock_refused_by_name.items())),
            last_refused=self.lock_last_refused)

    def set_parameters(self, parameter_list):
        """rclpy's ``set_parameters`` (each parameter on its own), the locked ones refused
        first (:meth:`_lock_refusal`)."""
        if not getattr(self, "_lock_active", False):
            return super().set_parameters(parameter_list)
        return [self._lock_refusal([p]) or super(ParameterLock, self).set_parameters([p])[0]
                for p in parameter_list]

    def set_parameters_atomically(self, parameter_list):
        """rclpy's ``set_parameters_atomically`` (what the SetParameters and
        SetParametersAtomically services call), refused as a whole when it holds a locked
        name: before rclpy's own checks (read-only, type, range), so a locked node answers
        every such set with the one reason."""
        refusal = self._lock_refusal(parameter_list)
        if refusal is not None:
            return refusal
        return super().set_parameters_atomically(parameter_list)
