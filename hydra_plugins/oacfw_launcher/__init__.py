"""oacfw's Hydra launcher (``hydra/launcher=oacfw_joblib``): see :mod:`oacfw.launch`."""
