"""Scale-out on Ray, kept outside :mod:`formation_env` (which never imports Ray).

* :mod:`.ray_engine`: the ``ray`` engine of ``formation-env evaluate --engine ray``.
"""
