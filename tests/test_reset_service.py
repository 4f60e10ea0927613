"""The Reset service works over DDS (in one process, on a private context and executor)."""

import time

from can_msgs.srv import Reset
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from scripted import shutdown_context


@pytest.mark.ros
def test_reset_service_request_and_response_cross_dds():
    context = Context()
    rclpy.init(context=context)
    server = rclpy.create_node('reset_server', context=context)
    client_node = rclpy.create_node('reset_client', context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        seen = []

        def on_reset(request, response):
            seen.append((request.seed, request.random_level, list(request.attributes)))
            response.success = True
            response.episode = 7
            response.task = 'point_mass:reach+' + '+'.join(request.attributes)
            return response

        server.create_service(Reset, '/sim/reset', on_reset)
        client = client_node.create_client(Reset, '/sim/reset')
        executor.add_node(server)
        executor.add_node(client_node)
        deadline = time.monotonic() + 20
        while not client.service_is_ready() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert client.service_is_ready()
        future = client.call_async(Reset.Request(seed=42, random_level=0.5,
                                                 attributes=['obstacle', 'obstacle']))
        executor.spin_until_future_complete(future, timeout_sec=20)
        response = future.result()
        assert seen == [(42, 0.5, ['obstacle', 'obstacle'])]
        assert response.success and response.episode == 7
        assert response.task == 'point_mass:reach+obstacle+obstacle'
    finally:
        executor.shutdown()
        client_node.destroy_node()
        server.destroy_node()
        shutdown_context(context)
