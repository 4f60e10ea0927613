"""
Wiring of the CAN graph: the nodes, their executables, parameters and remaps.

``compose_launcher`` runs compose.yaml's services as local processes, ``demo`` and ``ppo_loop``
run the graph as processes and ``supervise`` starts and stops them.
"""
