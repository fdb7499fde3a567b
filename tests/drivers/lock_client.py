"""Parameter client of tests/test_lock.py: what any participant on the domain can do to a
node's parameters, with plain rclpy service clients (no caller identity: there is none).

Command line::

    python tests/drivers/lock_client.py NODE_NAME OPS_JSON

OPS_JSON: a list of operations done in order:

* ``["get", NAME]``: ``NODE_NAME/get_parameters``;
* ``["set", NAME, VALUE]``: ``NODE_NAME/set_parameters`` (one parameter);
* ``["atomic", [[NAME, VALUE], ...]]``: ``NODE_NAME/set_parameters_atomically``;
* ``["transition", LABEL]``: ``NODE_NAME/change_state`` (a managed node);
* ``["lock_status", N, TIMEOUT, SETTLE]``: wait up to TIMEOUT s for a ``/diagnostics``
  array, received at least SETTLE s (default 0) after the op began, whose ``...: parameter
  lock`` status counts at least N refusals (``refused``) more than the previous
  ``lock_status`` found (the first: than 0).

Fast DDS may lose the response to the first call right after a service appears (its log:
"failed to send response (timeout)"): a call that gets no response within 10 s is sent once
more (``attempts`` says how often it was sent; a resent refused set may count twice).
Prints ``[{"op", ...result}, ...]``: get ``{name, type, value}``; set and atomic ``{ok,
reason, attempts}``; transition ``{ok, attempts}``; lock_status ``{level, message,
values}`` or ``{"missing": true}``.
"""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter

import common

#: Fields of rcl_interfaces/ParameterValue by type code.
_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
           5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
           8: "double_array_value", 9: "string_array_value"}


def main():
    name, ops = sys.argv[1], json.loads(sys.argv[2])
    node = common.start("lock_client")
    clients = {"get": node.create_client(GetParameters, f"{name}/get_parameters"),
               "set": node.create_client(SetParameters, f"{name}/set_parameters"),
               "atomic": node.create_client(SetParametersAtomically,
                                            f"{name}/set_parameters_atomically"),
               "transition": node.create_client(ChangeState, f"{name}/change_state")}
    diag = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diag.append, 50)

    def call(kind, req):
        cli = clients[kind]
        assert cli.wait_for_service(timeout_sec=30), f"no {kind} service"
        for attempt in (1, 2):
            fut = cli.call_async(req)
            rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
            if fut.done():
                return fut.result(), attempt
            cli.remove_pending_request(fut)
        raise SystemExit(f"{kind}: no response in two attempts")

    out = []
    seen_refused = 0                # what the last lock_status found
    for op in ops:
        kind = op[0]
        if kind == "get":
            res, _ = call("get", GetParameters.Request(names=[op[1]]))
            v = res.values[0]
            value = getattr(v, _FIELDS[v.type]) if v.type in _FIELDS else None
            if not isinstance(value, (bool, int, float, str)) and value is not None:
                value = [x if isinstance(x, (bool, int, float, str)) else str(x) for x in value]
            out.append(dict(op=kind, name=op[1], type=v.type, value=value))
        elif kind == "set":
            req = SetParameters.Request(parameters=[Parameter(op[1], value=op[2]).to_parameter_msg()])
            res, n = call("set", req)
            r = res.results[0]
            out.append(dict(op=kind, name=op[1], ok=r.successful, reason=r.reason, attempts=n))
        elif kind == "atomic":
            req = SetParametersAtomically.Request(
                parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in op[1]])
            res, n = call("atomic", req)
            out.append(dict(op=kind, names=[k for k, _ in op[1]], ok=res.result.successful,
                            reason=res.result.reason, attempts=n))
        elif kind == "transition":
            req = ChangeState.Request()
            req.transition.label = op[1]
            res, n = call("transition", req)
            out.append(dict(op=kind, label=op[1], ok=res.success, attempts=n))
        elif kind == "lock_status":
            want, t_end = seen_refused + int(op[1]), time.monotonic() + float(op[2])
            t_settled = time.monotonic() + (float(op[3]) if len(op) > 3 else 0.0)
            found = None
            diag.clear()
            while time.monotonic() < t_end:
                rclpy.spin_once(node, timeout_sec=0.1)
                if time.monotonic() < t_settled:
                    diag.clear()
                    continue
                for arr in diag:
                    for st_name, st in common.diag_status(arr).items():
                        if st_name.endswith(": parameter lock") and \
                                int(st["values"].get("refused", -1)) >= want:
                            found = st
                diag.clear()
                if found is not None:
                    break
            if found is not None:
                seen_refused = int(found["values"]["refused"])
            out.append(dict(op=kind, **(found if found is not None else {"missing": True})))
        else:
            raise SystemExit(f"unknown op {kind!r}")
    common.finish(node, out)


if __name__ == "__main__":
    main()
