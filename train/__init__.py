"""Training with stable-baselines3 (the ``train`` extra); ``formation_env`` never imports this.

* :mod:`train.adapters`: :class:`FormationSB3VecEnv`, the batched core as an SB3 ``VecEnv``
  in three modes (joint control, residual on the reference controller, parameter sharing
  over the vehicles).
* :mod:`train.run`: ``python -m train.run --config train/configs/<run>.json`` (PPO / SAC, BC
  warm start, progress bar, TensorBoard, evaluation on held-out seeds, checkpoints, --resume).
* :mod:`train.held_out`: scoring a model on held-out seeds during training (``eval.csv``).
* :mod:`train.policies`: a trained model as a policy of the registry (``sb3:<zip>``, an entry point).
"""
