"""
Call a service from a tool's node, with a deadline: what the tools and the ros2 stand-in share.

rclpy's ``call_async`` plus spinning until the future is done, with two lessons from a loaded
machine built in (see RESEND_S and SETTLE_S).
"""

import time
from typing import Optional

import rclpy
from rclpy.executors import Executor
from rclpy.node import Node

RESEND_S = 2.0
"""An idempotent request (a query, or setting a parameter) unanswered this long is sent again,
s: a response the server sent before its writer matched this client's reader is lost for good
(param_set in CI: 'did not answer within 10.0 s' from a node that was up)."""

SETTLE_S = 0.3
"""Wait after a new client sees its service, s: the request path is matched then, the response
path (the server's writer to this client's reader) a moment later; a response sent before is
lost ('failed to send response (timeout)', seen on a loaded machine). The tests' one-shot calls
(tests/scripted.call_once) wait as long. 0.3 s is a margin, not a measured bound: a client cannot
see the server's side of the match."""


def call_service(node: Node, service_type: type, name: str, request,
                 deadline: Optional[float], executor: Executor | None = None,
                 idempotent: bool = True, missing: str = ''):
    """
    Call ``name`` and spin ``node`` until it answers; raise TimeoutError past ``deadline``.

    ``deadline`` is a ``time.monotonic()`` time, None for none. An ``idempotent`` request is
    sent again when unanswered for RESEND_S; any other (a transition, a trigger) is sent once.
    ``missing`` is added to the error when the service never appears (a hint at the cause).
    """
    def late() -> bool:
        return deadline is not None and time.monotonic() > deadline

    client = node.create_client(service_type, name)
    try:
        while not client.service_is_ready():
            if late() or not node.context.ok():
                raise TimeoutError(f'service {name} is not available' + missing)
            rclpy.spin_once(node, executor=executor, timeout_sec=0.05)
        settle = time.monotonic() + SETTLE_S
        while time.monotonic() < settle:
            rclpy.spin_once(node, executor=executor, timeout_sec=0.05)
        future, sent = client.call_async(request), time.monotonic()
        while not future.done():
            if late() or not node.context.ok():
                raise TimeoutError(f'service {name} did not answer')
            if idempotent and time.monotonic() - sent > RESEND_S:
                client.remove_pending_request(future)
                future, sent = client.call_async(request), time.monotonic()
            rclpy.spin_once(node, executor=executor, timeout_sec=0.05)
        return future.result()
    finally:
        node.destroy_client(client)
