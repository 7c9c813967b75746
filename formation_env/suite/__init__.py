"""The evaluation suite: every policy on every scenario over perturbed seeds, and its figures.

* :mod:`.episode`: one episode as a function of names (:func:`.episode.episode`), its row;
* :mod:`.engines`: who runs the episodes (this process, worker processes, Ray);
* :mod:`.evaluate`: the resumable suite (``formation-env evaluate``) and its summary;
* :mod:`.figures`: the thesis's figures of one run and the comparison figures.
"""
