"""``hydra/sweeper=oacfw``: Hydra's basic sweeper (same sweep syntax, batches and jobs) that
composes at sweep scale (:mod:`oacfw.sweep.compose`): config files are loaded once per process,
and the early check composes one job per distinct override shape instead of every job.

It is oacfw's default sweeper (``conf/config.yaml``); ``hydra/sweeper=basic`` restores
Hydra's own.  Kept in Hydra's ``hydra_plugins`` namespace, where Hydra looks for plugins.
"""

# no ``from __future__ import annotations``: Hydra's plugin scanner executes this module
# before it is in sys.modules, where a dataclass with string annotations cannot be made
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Dict, List, Optional

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.config_store import ConfigStore


@dataclass
class OacfwSweeperConf:
    """The basic sweeper's parameters: ``max_batch_size`` (jobs per launch; null = all)
    and ``params`` (sweep parameters, as for ``hydra/sweeper=basic``)."""

    _target_: str = "hydra_plugins.oacfw_sweeper.oacfw_sweeper.OacfwSweeper"
    max_batch_size: Optional[int] = None
    params: Optional[Dict[str, str]] = None


ConfigStore.instance().store(group="hydra/sweeper", name="oacfw", node=OacfwSweeperConf,
                             provider="oacfw")


class OacfwSweeper(BasicSweeper):
    """Hydra's basic sweeper composing through :func:`oacfw.sweep.compose.share_composition`."""

    def setup(self, *, hydra_context: Any, task_function: Any, config: Any) -> None:  # noqa: D102
        from oacfw.sweep.compose import share_composition

        # before the launcher is made: it carries this config loader to its workers
        share_composition(hydra_context.config_loader)
        super().setup(hydra_context=hydra_context, task_function=task_function,
                      config=config)

    def sweep(self, arguments: List[str]) -> Any:  # noqa: D102
        from oacfw.sweep.launch import release_workers

        try:
            return super().sweep(arguments)
        finally:  # the leaderboard is written next: let idle workers exit meanwhile
            release_workers()

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        from oacfw.sweep.compose import representatives

        repo = self.hydra_context.config_loader.repository
        super().validate_batch_is_legal(representatives(batch, repo.group_exists))
