"""Training: the MuJoCo environment, rewards, models and the rsl-rl runner."""
