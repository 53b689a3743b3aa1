"""The sweep layer, under Hydra's multirun: composition at sweep scale
(:mod:`~oacfw.sweep.compose`), the lean joblib launch (:mod:`~oacfw.sweep.launch`) and a
sweep's progress and exit code (:mod:`~oacfw.sweep.progress`).  Hydra's plugin classes live
in the ``hydra_plugins`` namespace, where Hydra looks for them, and import this layer; it
never imports them."""
