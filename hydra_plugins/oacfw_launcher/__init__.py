"""oacfw's Hydra launcher (``hydra/launcher=oacfw_joblib``): see :mod:`oacfw.sweep.launch`."""
