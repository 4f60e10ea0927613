"""PPO for a CAN module: the config, PPO/GAE, the numpy update, the curriculum, the trainer."""
