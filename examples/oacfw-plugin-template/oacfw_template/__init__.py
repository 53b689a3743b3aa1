"""Template oacfw plugins: :mod:`.controller`, :mod:`.scenario`, :mod:`.metric`."""
