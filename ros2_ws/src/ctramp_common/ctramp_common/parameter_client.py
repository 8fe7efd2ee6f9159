"""Set and get another node's parameters through its services, as ``ros2 param set/get`` do.

rcl_interfaces/srv/SetParameters on ``<node>/set_parameters`` and GetParameters on
``<node>/get_parameters``; ``node_name`` is the full name, e.g. ``/robot1/inference``.
``spin_until(predicate, timeout_s) -> bool`` spins the caller's executor (the tests'
RosTestNode.spin_until), so nothing here blocks a node's own callbacks.
"""
from __future__ import annotations

from typing import Any, Callable

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python

SpinUntil = Callable[[Callable[[], bool], float], bool]


def _call(node: Node, srv_type: Any, service: str, request: Any, spin_until: SpinUntil, timeout_s: float) -> Any:
    client = node.create_client(srv_type, service)
    try:
        if not spin_until(client.service_is_ready, timeout_s):
            raise TimeoutError(f"service {service} is not available")
        future = client.call_async(request)
        if not spin_until(future.done, timeout_s):
            raise TimeoutError(f"no answer from {service} within {timeout_s:g} s")
        return future.result()
    finally:
        node.destroy_client(client)


def set_parameters(node: Node, node_name: str, values: dict[str, Any], spin_until: SpinUntil,
                   timeout_s: float = 10.0) -> list[SetParametersResult]:
    """One SetParametersResult per value, in order (each set on its own, as ``ros2 param set``)."""
    request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    return list(_call(node, SetParameters, f"{node_name}/set_parameters", request, spin_until, timeout_s).results)


def get_parameters(node: Node, node_name: str, names: list[str], spin_until: SpinUntil,
                   timeout_s: float = 10.0) -> dict[str, Any]:
    """name -> current value (Python types; None for an unset or undeclared parameter)."""
    response = _call(node, GetParameters, f"{node_name}/get_parameters", GetParameters.Request(names=names),
                     spin_until, timeout_s)
    return {name: parameter_value_to_python(v) for name, v in zip(names, response.values)}
