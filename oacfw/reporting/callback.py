"""Hydra callbacks: the leaderboard (and optionally the paper's figures) after every sweep.

Registered in ``conf/config.yaml`` under ``hydra.callbacks.leaderboard``::

    hydra:
      callbacks:
        leaderboard:
          _target_: oacfw.reporting.callback.LeaderboardCallback
          figures: false              # also render Figs. 6-10 into <sweep>/figures
          expected_controllers: []    # rows that must appear ("missing" if not run)
          expected_scenarios: []

``on_multirun_end`` writes ``leaderboard.{md,csv,html}``, ``metrics.csv`` and ``runs.csv``
into the sweep directory from every run found below it.  A failure here is logged, never
raised: the runs of the sweep are already on disk and ``oacfw-leaderboard DIR`` rebuilds
the table.

The OmegaConf resolver ``oacfw_installed`` that the paper experiment uses lives in
:mod:`oacfw.resolvers` (imported here too, so a launcher's worker process has it).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

import oacfw.resolvers  # noqa: F401  (registers ${oacfw_installed:...})
from oacfw.reporting.figures import render_figures
from oacfw.reporting.leaderboard import build, to_markdown
from oacfw.reporting.publish import write_leaderboard
from oacfw.reporting.runs import load_runs

log = logging.getLogger(__name__)


class LeaderboardCallback(Callback):
    """Write the leaderboard (and, with ``figures=True``, Figs. 6-10) after a sweep."""

    def __init__(self, figures: bool = False, expected_controllers: Any = (),
                 expected_scenarios: Any = (), title: str | None = None) -> None:
        self.figures = bool(figures)
        self.expected_controllers = [str(c) for c in (expected_controllers or ())]
        self.expected_scenarios = [str(s) for s in (expected_scenarios or ())]
        self.title = title

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        try:
            self.write(sweep_dir)
        except Exception:  # the sweep's runs are on disk; never lose them to a table
            log.exception("oacfw: writing the leaderboard into %s failed; rebuild it with "
                          "`oacfw-leaderboard %s -o %s`", sweep_dir, sweep_dir, sweep_dir)

    def write(self, sweep_dir: Path) -> dict[str, Path]:
        runs, bad = load_runs([sweep_dir])
        figures: list[Path] = []
        if self.figures and runs:
            try:
                figures = render_figures([r.path for r in runs], sweep_dir / "figures")
            except Exception:
                log.exception("oacfw: rendering the figures failed")
        lb = build(runs, bad, self.expected_controllers, self.expected_scenarios)
        title = self.title or f"oacfw leaderboard - {sweep_dir.name}"
        paths = write_leaderboard(lb, sweep_dir, figures, title)
        print(to_markdown(lb), end="")
        print(f"leaderboard -> {paths['html']}" + (f"; figures -> {sweep_dir / 'figures'}"
                                                   if figures else ""))
        return paths
