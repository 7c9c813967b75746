"""Training scripts (stable-baselines3, the ``train`` extra); formation_env never imports them."""
