"""The environment layer: one step pipeline and the front ends on it.

* :mod:`.options`: :class:`EnvOptions` and the reference controller they name;
* :mod:`.episode`: :class:`Episodes`, the step pipeline (costs, step, contacts, rewards,
  episode end, infos) every front end calls;
* :mod:`.observations`: the local observation of each vehicle (a new feature goes here);
* :mod:`.pettingzoo_env`, :mod:`.gym_env`, :mod:`.vector_env`: PettingZoo, Gymnasium and
  batched vector front ends; :mod:`.simulate`: recorded episodes under a policy (one, or a batch of seeds);
* :mod:`.rendering`: frames, imported lazily.
"""
