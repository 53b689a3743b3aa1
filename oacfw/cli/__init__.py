"""The command-line layer: the ``oacfw`` Hydra app (:mod:`~oacfw.cli.app`), ``--help``
(:mod:`~oacfw.cli.help`), override checks (:mod:`~oacfw.cli.overrides`), Hydra resolvers
(:mod:`~oacfw.cli.resolvers`), ``oacfw-plugins`` (:mod:`~oacfw.cli.plugins`) and stdout
whose reader may go away (:mod:`~oacfw.cli.pipe`).  Below reporting and the console
scripts (:mod:`oacfw.console`); nothing below imports it."""
