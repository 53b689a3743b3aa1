"""Reporting, on top of the core: loading run directories (:mod:`.runs`), the leaderboard
table (:mod:`.leaderboard`), its HTML page (:mod:`.html`), the paper's figures
(:mod:`.figures`), writing them all and the ``oacfw-leaderboard`` command (:mod:`.publish`),
and the Hydra sweep callback (:mod:`.callback`).

Layers: ``runs`` <- ``leaderboard`` <- ``html``; ``runs`` <- ``figures``; all <- ``publish``
<- ``callback``.  Nothing in the core (``oacfw.*`` outside this package) imports it.
"""
