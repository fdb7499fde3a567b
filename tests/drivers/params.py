"""Parameter client of tests/test_node.py: sets and gets parameters of a running node.

Command line::

    python tests/drivers/params.py NODE_NAME OPS_JSON

OPS_JSON: ``[["set", name, value] | ["get", name], ...]``, done in order through the node's
``NODE_NAME/set_parameters`` and ``NODE_NAME/get_parameters`` services. Prints
``[{"name", "ok", "reason"} (set) | {"name", "value"} (get), ...]``.
"""

import json
import sys

import rclpy
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter

import common


def main():
    name, ops = sys.argv[1], json.loads(sys.argv[2])
    node = common.start("param_driver")
    set_cli = node.create_client(SetParameters, f"{name}/set_parameters")
    get_cli = node.create_client(GetParameters, f"{name}/get_parameters")
    assert set_cli.wait_for_service(timeout_sec=15) and get_cli.wait_for_service(timeout_sec=15)

    def call(cli, req):
        fut = cli.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
        return fut.result()

    out = []
    for item in ops:
        if item[0] == "set":
            req = SetParameters.Request(parameters=[Parameter(item[1], value=item[2]).to_parameter_msg()])
            r = call(set_cli, req).results[0]
            out.append(dict(name=item[1], ok=r.successful, reason=r.reason))
        else:
            v = call(get_cli, GetParameters.Request(names=[item[1]])).values[0]
            out.append(dict(name=item[1], value=[None, v.bool_value, v.integer_value, v.double_value,
                                                 v.string_value][v.type] if v.type <= 4 else None))
    common.finish(node, out)


if __name__ == "__main__":
    main()
