"""The evaluation suite: every policy on every scenario over perturbed seeds, and its figures.

* :mod:`.evaluate`: the resumable suite (``formation-env evaluate``) and its summary;
* :mod:`.figures`: the thesis's figures of one run and the comparison figures.
"""
