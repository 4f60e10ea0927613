# Parameters of sim_node (can_sim/can_sim/ros/sim_node.py, SimNodeConfig documents each).
/**/sim_node:  # any namespace (a bare "sim_node:" key only matches the root namespace)
  ros__parameters:
    task: point_mass:reach+obstacle
    mode: lockstep          # lockstep | realtime
    rate_hz: 50.0           # realtime control rate
    action_timeout: 5.0     # lockstep: wait this long for each action, s
    fallback: zero          # zero | hold
    seed: 0
    random_level: 1.0
    max_episodes: 0         # 0: run until shut down
    min_subscribers: 1
    start_timeout: 0.0      # 0: wait for the cascade forever
    start_delay: 0.5
    episode_steps: 0        # 0: the robot's default time limit
    action_topic: action    # the final action; `ros2 param set` moves it at runtime
    paused: false           # settable at runtime: hold the simulation between two steps
    scene_rate_hz: -1.0     # scene topics: -1 every step (lockstep) / 30 a wall second (realtime); 0 off
    max_backlog_steps: 800  # lockstep: each 800 steps, hold until subscribers acknowledged them; 0 off
    use_sim_time: false     # the standard parameter: stamps from the simulated clock (/clock)
