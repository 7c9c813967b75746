"""The simulation layer: physics and geometry as batched pure functions, the task, the core.

* :mod:`.dynamics`: zero-order-hold double integrators;
* :mod:`.formation`: formation shapes and graphs; :mod:`.reference`: leader trajectories;
  :mod:`.obstacles`: obstacles; :mod:`.scenario`: the task as one frozen dataclass;
* :mod:`.state`: the global state vector's layout; :mod:`.geometry`: relative quantities;
* :mod:`.fastpaths`: the few speed-specialised kernels, each beside its plain version;
* :mod:`.core`: :class:`BatchCore`, B copies of a scenario stepped as arrays;
* :mod:`.metrics`: metrics of a recorded trajectory.

Nothing here imports the control layer or the environments.
"""
