"""Hydra callbacks: the leaderboard (and optionally the paper's figures) after every sweep.

Registered in ``conf/config.yaml`` under ``hydra.callbacks.leaderboard``::

    hydra:
      callbacks:
        leaderboard:
          _target_: oacfw.callbacks.LeaderboardCallback
          figures: false              # also render Figs. 6-10 into <sweep>/figures
          expected_controllers: []    # rows that must appear ("missing" if not run)
          expected_scenarios: []

``on_multirun_end`` writes ``leaderboard.{md,csv,html}``, ``metrics.csv`` and ``runs.csv``
into the sweep directory from every run found below it.  A failure here is logged, never
raised: the runs of the sweep are already on disk and ``oacfw-leaderboard DIR`` rebuilds
the table.

Importing this module also registers the OmegaConf resolver ``oacfw_installed`` (see
:func:`installed`), which the paper experiment uses to sweep over the controllers that
are actually installed.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger("oacfw.callbacks")


def installed(kind: str, *names: str) -> str:
    """``${oacfw_installed:controller,baseline,flacco,...}``: the comma-joined subset of
    ``names`` registered as plugins of ``kind`` (in the given order); the others are
    logged as missing.  Used in sweeper parameters so that a sweep runs what exists; the
    leaderboard then lists the absent ones as ``missing`` (``expected_controllers``)."""
    from oacfw.registry import default_registry

    reg = default_registry()
    have = set(reg.names(kind))
    keep = [n for n in names if n in have]
    missing = [n for n in names if n not in have]
    if missing:
        log.warning("oacfw: %s(s) not installed, not run: %s", kind, ", ".join(missing))
    if not keep:
        raise ValueError(f"none of the {kind}s {', '.join(names)} is installed")
    return ",".join(keep)


if not OmegaConf.has_resolver("oacfw_installed"):
    OmegaConf.register_new_resolver("oacfw_installed", installed)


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
        from oacfw.leaderboard import build, load_runs, to_markdown, write_leaderboard

        runs, bad = load_runs([sweep_dir])
        figures: list[Path] = []
        if self.figures and runs:
            from oacfw.figures import render_figures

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
