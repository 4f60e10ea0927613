"""
The ``ros2`` stand-in's verbs, for where ros2cli is not installed (it is not on PyPI).

``tools/bin/ros2`` runs ``python -m can_ros.cli``: ``ros2 run`` (:mod:`can_ros.run`), and the
introspection verbs users reach for first, with ros2cli's names, arguments and output shapes:
``node list|info``, ``topic list|info|type|echo|pub|hz``, ``param list|get|set|describe``,
``service list|type|call`` and ``lifecycle nodes|get|set|list``. Everything goes through
rclpy's graph API and the nodes' standard services; there is no daemon.
"""
