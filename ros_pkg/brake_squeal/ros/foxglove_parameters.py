"""The Parameters capability of the Foxglove bridge: the nodes' parameters for its clients.

Owns: the mixin :class:`ParameterCapability` of
:class:`~brake_squeal.ros.foxglove_bridge.FoxgloveBridge` (the nodes' parameter services
as clients of the bridge's node, with one retry of a lost response; gets; sets, refused
by the bridge unless ``allow_parameter_set``, a node's refusal published as an error
status; changes pushed from ``/parameter_events``) and the conversion of rcl_interfaces
parameter values to and from Foxglove's (one table of value fields).

May import: rclpy (through the bridge's node), rcl_interfaces, foxglove (foxglove-sdk),
``ros.foxglove_protocol``.
"""

import collections
import threading

from brake_squeal.ros import foxglove_protocol

__all__ = ["ParameterCapability", "SERVICE_TIMEOUT_S"]

#: How long a parameter service call may take, and the wait for a service [s].
SERVICE_TIMEOUT_S = 2.0


class ParameterCapability:
    """Mixin: the Parameters capability (see the module docstring). Uses the bridge's
    ``node``, ``server``, ``stats``, ``param_filter``, ``allow_parameter_set``, ``_own``
    and the state :meth:`_init_parameters` sets up."""

    def _init_parameters(self):
        """The capability's state (before the server starts)."""
        self._param_lock = threading.RLock()
        self._param_clients = {}          # (node fqn, kind) -> client
        self._param_subscribed = set()

    def _client(self, fqn, kind):
        from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
        srv = {"list": ListParameters, "get": GetParameters, "set": SetParameters}[kind]
        key = (fqn, kind)
        if key not in self._param_clients:
            self._param_clients[key] = self.node.create_client(srv, f"{fqn}/{kind}_parameters")
        return self._param_clients[key]

    def _call(self, fqn, kind, request):
        cli = self._client(fqn, kind)
        if not cli.wait_for_service(timeout_sec=SERVICE_TIMEOUT_S):
            raise TimeoutError(f"{fqn}: no {kind}_parameters service")
        # Fast DDS may lose the response to the first call right after a service appears
        # (server side: "failed to send response"): a call without a response is sent once more
        for _attempt in range(2):
            done = threading.Event()
            fut = cli.call_async(request)
            fut.add_done_callback(lambda f: done.set())
            if done.wait(SERVICE_TIMEOUT_S):
                return fut.result()
            cli.remove_pending_request(fut)
        raise TimeoutError(f"{fqn}: {kind}_parameters timed out (twice {SERVICE_TIMEOUT_S:g} s)")

    def parameter_nodes(self):
        """Fully qualified names of the nodes with parameter services (not the bridge)."""
        services = {name for name, _ in self.node.get_service_names_and_types()}
        out = []
        for name, ns in self.node.get_node_names_and_namespaces():
            if (name, ns) == self._own:
                continue
            fqn = f"{ns.rstrip('/')}/{name}"
            if f"{fqn}/get_parameters" in services and f"{fqn}/list_parameters" in services:
                out.append(fqn)
        return sorted(set(out))

    def _values(self, fqn, names):
        from rcl_interfaces.srv import GetParameters
        res = self._call(fqn, "get", GetParameters.Request(names=list(names)))
        return list(zip(names, res.values))

    def get_parameters(self, names):
        """Foxglove Parameters (list of ``foxglove.Parameter``) of ``names`` (``/node.param``;
        empty: every parameter of every node). Unknown names and unreachable nodes are left out."""
        from rcl_interfaces.srv import ListParameters
        wanted = collections.defaultdict(list)
        with self._param_lock:
            if not names:
                for fqn in self.parameter_nodes():
                    try:
                        res = self._call(fqn, "list", ListParameters.Request(depth=0))
                    except TimeoutError as exc:
                        foxglove_protocol.say(f"parameters: {exc}")
                        continue
                    wanted[fqn] = sorted(res.result.names)
            else:
                for name in names:
                    try:
                        fqn, param = foxglove_protocol.split_parameter_name(name)
                    except ValueError:
                        continue
                    wanted[fqn].append(param)
            out = []
            for fqn, params in wanted.items():
                params = [p for p in params if self.param_filter(foxglove_protocol.parameter_name(fqn, p))]
                if not params:
                    continue
                try:
                    values = self._values(fqn, params)
                except TimeoutError as exc:
                    foxglove_protocol.say(f"parameters: {exc}")
                    continue
                for p, v in values:
                    if v.type != foxglove_protocol.NOT_SET:
                        out.append(_to_fox(foxglove_protocol.parameter_name(fqn, p), v))
            return out

    def set_parameters(self, params):
        """Set Foxglove parameters on their nodes; returns every one with its value after the
        attempt (unchanged where the node rejected it, which also publishes the node's reason
        as an error status with id ``parameter/<name>``: a locked node's is ``parameters are
        locked``). Without :attr:`allow_parameter_set` nothing is sent to a node: each set
        gets :data:`~brake_squeal.ros.foxglove_protocol.READ_ONLY_REASON` and its current
        value."""
        from foxglove import StatusLevel
        from rcl_interfaces.msg import Parameter as RosParameter
        from rcl_interfaces.srv import SetParameters
        out = []
        with self._param_lock:
            for p in params:
                full = p.name
                self.stats.parameter_sets += 1
                try:
                    fqn, name = foxglove_protocol.split_parameter_name(full)
                    if not self.param_filter(full):
                        raise ValueError("not served by this bridge (--params)")
                    if not self.allow_parameter_set:
                        self.stats.parameter_sets_read_only += 1
                        raise ValueError(foxglove_protocol.READ_ONLY_REASON)
                    (_, current), = self._values(fqn, [name])
                    code, value = foxglove_protocol.from_foxglove(p.get_value(), current.type or None)
                    res = self._call(fqn, "set", SetParameters.Request(
                        parameters=[RosParameter(name=name, value=_ros_value(code, value))]))
                    result = res.results[0]
                    if not result.successful:
                        raise ValueError(result.reason or "rejected by the node")
                    self.server.remove_status([f"parameter/{full}"])
                except (ValueError, TimeoutError) as exc:
                    self.stats.parameter_sets_rejected += 1
                    self.server.publish_status(f"setting {full} failed: {exc}", StatusLevel.Error,
                                               id=f"parameter/{full}")
                    foxglove_protocol.say(f"set {full} rejected: {exc}")
                try:
                    fqn, name = foxglove_protocol.split_parameter_name(full)
                    (_, v), = self._values(fqn, [name])
                    if v.type != foxglove_protocol.NOT_SET:
                        out.append(_to_fox(full, v))
                except (ValueError, TimeoutError):
                    pass
        return out

    def _on_parameter_event(self, event):
        """Push changes of subscribed parameters (``/parameter_events``) to the clients."""
        if not self._param_subscribed:
            return
        fqn = event.node
        changed = [_to_fox(foxglove_protocol.parameter_name(fqn, p.name), p.value)
                   for p in list(event.new_parameters) + list(event.changed_parameters)
                   if foxglove_protocol.parameter_name(fqn, p.name) in self._param_subscribed]
        if changed:
            self.server.publish_parameter_values(changed)


def _to_fox(name, value):
    """foxglove.Parameter of an rcl_interfaces ParameterValue (the type map:
    :data:`~brake_squeal.ros.foxglove_protocol.PARAMETER_KINDS`)."""
    from foxglove import Parameter, ParameterType
    kind = foxglove_protocol.PARAMETER_KINDS.get(value.type)
    if kind is None:
        return Parameter(name)
    native, _hint = foxglove_protocol.to_foxglove(value.type, getattr(value, kind.field))
    if kind.sdk_type is None:
        return Parameter(name, value=native)
    return Parameter(name, value=native, type=getattr(ParameterType, kind.sdk_type))


def _ros_value(code, value):
    """rcl_interfaces ParameterValue of a type code and value (from
    :func:`~brake_squeal.ros.foxglove_protocol.from_foxglove`)."""
    from rcl_interfaces.msg import ParameterValue
    v = ParameterValue(type=code)
    field_name = foxglove_protocol.PARAMETER_KINDS[code].field
    setattr(v, field_name,
            [bytes([b]) for b in value] if code == foxglove_protocol.BYTE_ARRAY else value)
    return v
