"""Compiled kernels: whole episodes of the reference controller at C speed (numba).

One source of truth: every kernel here is plain Python on scalars and small arrays, compiled
by numba's ``njit`` (cached on disk, so a new process loads it instead of compiling again)
and run as written when numba is missing or ``NUMBA_DISABLE_JIT=1`` (the tests run both).
Each kernel mirrors an array function of :mod:`formation_env.control` or
:mod:`formation_env.sim`, and ``tests/test_compiled.py`` checks each against its twin.

* :mod:`.smooth_nsb`: the smooth obstacle layer of one batch row
  (:mod:`formation_env.control.nsb_smooth`);
* :mod:`.reference`: one step of the reference's law (Nash product, the obstacle layer,
  saturation) for a row and for a batch: what ``NashNSBBCPolicy.act`` calls;
* :mod:`.rollout`: the episode loop (that step, the memory, the recorded arrays, the
  running costs, the dynamics);
* :mod:`.costs`: the players' running costs and the nearest-vehicle distances of a batch,
  row by row: what the batched core's steps call (:mod:`formation_env.sim.fastpaths`), and the
  episode loop's costs;
* :mod:`.layout`: the batched core's relative geometry (errors to the slots, obstacle offsets
  and distances) and its packed state vectors, row by row (:mod:`formation_env.sim.fastpaths`);
* :mod:`.step`: the batched core's whole step for large batches (the move, then the slots,
  the obstacles, the clearances, the edge costs and the packed state of the state reached),
  one pass over each row with the arithmetic of :mod:`.layout` and :mod:`.costs`.

The kernels import nothing else of the package (settings come as arrays: the plan's
:meth:`~formation_env.control.policy.RolloutPlan.settings`), so the controllers, one layer
up, can call them.

:class:`~formation_env.NashNSBBCPolicy` computes each call here (its ``compiled`` option), and
:func:`formation_env.simulate` runs an episode here when its policy offers a plan
(:meth:`Policy.rollout_plan`, a :class:`~formation_env.control.policy.RolloutPlan`) and numba is
installed; otherwise it steps the array code. Nothing here imports numba until an episode
runs (:mod:`.jit`): importing numba takes most of a second.
"""
