# sim_node of the compose graph (compose.yaml, service sim), node /can/sim_node.
# Keys are fully qualified: a plain `sim_node:` key does not match a node in namespace /can.
# task, min_subscribers, max_episodes and episode_steps are set on the command line from the
# CAN_* variables of compose.yaml; every parameter is documented in can_sim/config/sim_node.yaml.
/can/sim_node:
  ros__parameters:
    use_sim_time: true      # stamps from the simulated clock this node publishes on /clock
    mode: lockstep          # lockstep | realtime
    rate_hz: 50.0           # realtime control rate
    action_timeout: 5.0     # lockstep: wait this long for each action, s
    fallback: zero          # zero | hold
    seed: 0
    random_level: 1.0
    start_timeout: 0.0      # 0: wait for the cascade forever
    start_delay: 1.0        # after the cascade connected, let discovery settle, s
