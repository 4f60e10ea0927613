"""
Call a service from a tool's node, with a deadline: what the lifecycle and trigger tools share.

rclpy's ``call_async`` plus spinning until the future is done, with two lessons from a loaded
machine built in (see RESEND_S and SETTLE_S).
"""

import time

import rclpy
from rclpy.executors import Executor
from rclpy.node import Node

RESEND_S = 2.0
"""A query (get_state, get_available_transitions) unanswered this long is sent again, s."""

SETTLE_S = 0.3
"""Wait after a new client sees its service, s: the request path is matched then, the response
path (the server's writer to this client's reader) a moment later; a response sent before is
lost ('failed to send response (timeout)', seen on a loaded machine). The tests' one-shot calls
(tests/scripted.call_once) wait as long. 0.3 s is a margin, not a measured bound: a client cannot
see the server's side of the match."""


def call_service(node: Node, service_type: type, name: str, request, deadline: float,
                 executor: Executor | None = None, query: bool = True):
    """
    Call ``name`` and spin ``node`` until it answers; raise TimeoutError past ``deadline``.

    A ``query`` (no side effect) is sent again when unanswered for RESEND_S; a transition is
    sent once.
    """
    client = node.create_client(service_type, name)
    try:
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise TimeoutError(f'no {name} service (is the node a lifecycle node?)')
            rclpy.spin_once(node, executor=executor, timeout_sec=0.05)
        settle = time.monotonic() + SETTLE_S
        while time.monotonic() < settle:
            rclpy.spin_once(node, executor=executor, timeout_sec=0.05)
        future, sent = client.call_async(request), time.monotonic()
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f'{name} did not answer')
            if query and time.monotonic() - sent > RESEND_S:
                client.remove_pending_request(future)
                future, sent = client.call_async(request), time.monotonic()
            rclpy.spin_once(node, executor=executor, timeout_sec=0.05)
        return future.result()
    finally:
        node.destroy_client(client)
