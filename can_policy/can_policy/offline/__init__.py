"""PPO from recorded bags: transitions rebuilt from rosbag2 episodes, and the update on them."""
