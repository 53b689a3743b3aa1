"""The command-line layer: the ``oacfw`` Hydra app (:mod:`~oacfw.cli.app`), ``--help``
(:mod:`~oacfw.cli.help`), override checks (:mod:`~oacfw.cli.overrides`), Hydra resolvers
(:mod:`~oacfw.cli.resolvers`) and ``oacfw-plugins`` (:mod:`~oacfw.cli.plugins`).  The top
layer beside reporting: nothing below imports it."""
