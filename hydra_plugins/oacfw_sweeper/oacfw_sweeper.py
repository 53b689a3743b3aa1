"""``hydra/sweeper=oacfw``: Hydra's basic sweeper (same sweep syntax, batches and jobs) that
composes at sweep scale (:mod:`oacfw.sweep.compose`): config files are loaded once per process,
and the early check composes one job per distinct override shape instead of every job.

A batch whose jobs select a plant that drives exclusive hardware (a real robot: one
episode at a time) is handed to the launcher one job per launch, whatever the launcher
(:mod:`oacfw.sweep.exclusive`).

It is oacfw's default sweeper (``conf/config.yaml``); ``hydra/sweeper=basic`` restores
Hydra's own.  Kept in Hydra's ``hydra_plugins`` namespace, where Hydra looks for plugins.
"""

# no ``from __future__ import annotations``: Hydra's plugin scanner executes this module
# before it is in sys.modules, where a dataclass with string annotations cannot be made
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.config_store import ConfigStore

log = logging.getLogger(__name__)


@dataclass
class OacfwSweeperConf:
    """The basic sweeper's parameters: ``max_batch_size`` (jobs per launch; null = all)
    and ``params`` (sweep parameters, as for ``hydra/sweeper=basic``)."""

    _target_: str = "hydra_plugins.oacfw_sweeper.oacfw_sweeper.OacfwSweeper"
    max_batch_size: Optional[int] = None
    params: Optional[Dict[str, str]] = None


ConfigStore.instance().store(group="hydra/sweeper", name="oacfw", node=OacfwSweeperConf,
                             provider="oacfw")


class LauncherRefused(Exception):
    """The launcher raised at its first launch, before any job of the sweep started (e.g.
    ``hydra.launcher.n_jobs=0``: joblib's ValueError)."""


def _entries(sweep_dir: Path) -> set:
    """What the sweep directory holds (the job directories a launch would add)."""
    try:
        return {p.name for p in sweep_dir.iterdir()}
    except OSError:
        return set()


def _first_launch(launch: Any, batch: Any, idx: int, sweep_dir: Path, before: set,
                  config: Any) -> Any:
    """``launch(batch)``; an exception before any job directory appeared is the launcher
    refusing its configuration: :class:`LauncherRefused`, naming it and its parameters."""
    try:
        return launch(batch, initial_job_idx=idx)
    except Exception as exc:
        if _entries(sweep_dir) - before - {"multirun.yaml"}:
            raise  # jobs had started: not a refusal (their results are on disk)
        from omegaconf import OmegaConf

        name = config.hydra.runtime.choices.get("hydra/launcher", "?")
        params = {k: v for k, v in OmegaConf.to_container(config.hydra.launcher).items()
                  if k != "_target_"}
        shown = ", ".join(f"{k}={v!r}" for k, v in params.items())
        raise LauncherRefused(
            f"the launcher {name} refused the sweep before any job started: "
            f"{type(exc).__name__}: {exc}. Its parameters (hydra.launcher.<name>=...): "
            f"{shown or 'none'}; no job ran") from exc


class OacfwSweeper(BasicSweeper):
    """Hydra's basic sweeper composing through :func:`oacfw.sweep.compose.share_composition`,
    launching exclusive-hardware jobs one at a time."""

    def __init__(self, max_batch_size: Optional[int], params: Optional[Dict[str, str]] = None):
        super().__init__(max_batch_size=max_batch_size, params=params)
        self._queued: List[Sequence[str]] = []  # jobs of a checked batch, launched in turn
        self._checked = False  # the batch get_job_batch returned was composed there

    def setup(self, *, hydra_context: Any, task_function: Any, config: Any) -> None:  # noqa: D102
        from oacfw.sweep.compose import share_composition

        # before the launcher is made: it carries this config loader to its workers
        share_composition(hydra_context.config_loader)
        super().setup(hydra_context=hydra_context, task_function=task_function,
                      config=config)

    def sweep(self, arguments: List[str]) -> Any:
        """Hydra's basic sweep, refused at once (nothing written, exit 2) when the sweep
        directory holds another sweep's runs (:func:`oacfw.run.rundir.check_sweep_dir`);
        the jobs' exit codes are recorded for ``oacfw``'s (:mod:`oacfw.sweep.progress`)."""
        from oacfw.errors import ConfigError, OacfwError
        from oacfw.run.rundir import check_sweep_dir
        from oacfw.sweep import progress
        from oacfw.sweep.launch import release_workers

        try:
            check_sweep_dir(self.config)
        except OacfwError as exc:
            progress.refuse(self.config.hydra.sweep.dir, str(exc),
                            2 if isinstance(exc, ConfigError) else 1)
            return []
        sweep_dir = Path(self.config.hydra.sweep.dir)
        before = _entries(sweep_dir)
        first = self.launcher.launch
        self.launcher.launch = lambda batch, initial_job_idx: (  # the first launch, watched
            _first_launch(first, batch, initial_job_idx, sweep_dir, before, self.config)
            if initial_job_idx == 0 else first(batch, initial_job_idx=initial_job_idx))
        try:
            returns = super().sweep(arguments)
            progress.record_jobs(returns)
            return returns
        except LauncherRefused as exc:  # before any job started: no job ran, no board
            progress.refuse(sweep_dir, str(exc), 2)
            return []
        finally:  # the leaderboard is written next: let idle workers exit meanwhile
            self.launcher.launch = first
            release_workers()

    def _compose(self, batch: Sequence[Sequence[str]]) -> List[Any]:
        """One composed config per override shape of ``batch`` (Hydra's early check)."""
        from oacfw.sweep.compose import representatives

        loader = self.hydra_context.config_loader
        return [loader.load_sweep_config(master_config=self.config,
                                         sweep_overrides=list(overrides))
                for overrides in representatives(batch, loader.repository.group_exists)]

    def get_job_batch(self) -> Sequence[Sequence[str]]:  # noqa: D102
        from oacfw.sweep.exclusive import exclusive_plants

        self._checked = True
        if self._queued:
            return [self._queued.pop(0)]
        batch = super().get_job_batch()
        plants = exclusive_plants(self._compose(batch))
        if plants and len(batch) > 1:
            log.info("Plant %s drives exclusive hardware: the %d jobs of this batch run one "
                     "at a time", ", ".join(plants), len(batch))
            self._queued = list(batch[1:])
            return [batch[0]]
        return batch

    def is_done(self) -> bool:  # noqa: D102
        return not self._queued and super().is_done()

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:  # noqa: D102
        if self._checked:  # composed in get_job_batch, just before
            self._checked = False
            return
        self._compose(batch)
