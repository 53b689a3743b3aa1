"""oacfw's Hydra sweeper (``hydra/sweeper=oacfw``): see :mod:`oacfw.sweep.compose`."""
