"""Hydra callbacks: the leaderboard (and optionally the paper's figures) after every sweep.

Registered in ``conf/config.yaml`` under ``hydra.callbacks.leaderboard``::

    hydra:
      callbacks:
        leaderboard:
          _target_: oacfw.reporting.callback.LeaderboardCallback
          figures: false              # also render Figs. 6-10 into <sweep>/figures
          expected_controllers: []    # rows that must appear ("missing" if not run)
          expected_scenarios: []
          reference_runs: []          # extra runs a figure needs, e.g. Fig. 9a's baseline
                                      # without obstacle (see LeaderboardCallback)

``on_job_end`` writes the run's web replay (``replay.html``, :mod:`oacfw.reporting.replay`)
into its directory when the run's configuration says ``view=true``, in the process that ran
it (a sweep's workers share the work).  ``on_multirun_end`` writes ``leaderboard.{md,csv,html}``, ``metrics.csv`` and ``runs.csv``
into the sweep directory from every run found below it.  A failure here is logged, never
raised: the runs of the sweep are already on disk and ``oacfw-leaderboard DIR`` rebuilds
the table.

The OmegaConf resolver ``oacfw_installed`` that the paper experiment uses lives in
:mod:`oacfw.cli.resolvers` (imported here too, so a launcher's worker process has it).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

import oacfw.cli.resolvers  # noqa: F401  (registers ${oacfw_installed:...})
from oacfw.cli.pipe import emit

# The reporting modules (scipy.stats, ~1 s to import) are imported in write(), at the end of
# the sweep: a launcher ships this callback to every worker process with each job, and a
# worker never writes a leaderboard.

log = logging.getLogger(__name__)


class LeaderboardCallback(Callback):
    """Write the leaderboard (and, with ``figures=True``, Figs. 6-10) after a sweep.

    ``reference_runs``: runs outside the sweep's product that a figure needs, each a
    mapping ``{name, controller, scenario, scenario_params}``; they run (unless already
    there) into ``<sweep>/reference/<name>/`` with the sweep's plant, seed, rate and
    ordinary overrides, and the scenario parameters given on top.  The paper experiment
    adds its "no obstacle" baseline for Fig. 9(a) this way (a Hydra sweep is a product of
    its parameters, and this one run is not in it).  A reference run that fails is
    reported in the leaderboard like any run.
    """

    def __init__(self, figures: bool = False, expected_controllers: Any = (),
                 expected_scenarios: Any = (), title: str | None = None,
                 reference_runs: Any = ()) -> None:
        self.reference_runs = [dict(r) for r in (reference_runs or ())]
        self.figures = bool(figures)
        self.expected_controllers = [str(c) for c in (expected_controllers or ())]
        self.expected_scenarios = [str(s) for s in (expected_scenarios or ())]
        self.title = title

    def on_job_end(self, config: DictConfig, job_return: Any = None, **kwargs: Any) -> None:
        from omegaconf import OmegaConf

        if OmegaConf.select(config, "view", default=False) is not True:
            return
        run_dir = Path(str(config.hydra.runtime.output_dir))
        if not (run_dir / "result.json").is_file():
            return  # refused before it ran (another run's directory): nothing to draw
        from oacfw.run.rundir import result_status

        if result_status(run_dir) == "invalid":
            return  # its configuration was refused (the error said why): nothing ran
        try:
            from oacfw.reporting.replay import write_replay

            page = write_replay(run_dir)
        except Exception as exc:  # the run is on disk; `oacfw-view DIR` retries
            log.warning("oacfw: no replay for %s: %s: %s", run_dir, type(exc).__name__, exc)
        else:
            log.info("oacfw: replay -> %s", page)
            emit(f"  replay -> {page}")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        from oacfw.sweep import progress

        sweep_dir = Path(str(config.hydra.sweep.dir))
        if progress.refused(sweep_dir):  # nothing ran: the directory keeps its board
            return
        try:
            self.run_references(config, sweep_dir)
        except Exception:  # the sweep's own runs are on disk either way
            log.exception("oacfw: a reference run failed to start")
        try:
            self.write(sweep_dir)
        except Exception:  # the sweep's runs are on disk; never lose them to a table
            log.exception("oacfw: writing the leaderboard into %s failed; rebuild it with "
                          "`oacfw-leaderboard %s -o %s`", sweep_dir, sweep_dir, sweep_dir)

    def run_references(self, config: DictConfig, sweep_dir: Path) -> list[Path]:
        """Run every missing reference run (see the class docstring); returns their dirs."""
        from oacfw.cli.app import spec_dict
        from oacfw.reporting.runs import REFERENCE_DIR
        from oacfw.run.runner import run

        from omegaconf import OmegaConf

        # the run keys only: the hydra node holds per-job interpolations (hydra.job.num)
        base = spec_dict(OmegaConf.masked_copy(config, [k for k in config if k != "hydra"]))
        done = []
        for ref in self.reference_runs:
            out = sweep_dir / REFERENCE_DIR / str(ref["name"])
            done.append(out)
            if (out / "result.json").exists():
                continue
            scenario_params = {**base["scenario"]["params"], **dict(ref.get("scenario_params") or {})}
            spec = {**base, "controller": {"name": str(ref["controller"]), "params": {}},
                    "scenario": {"name": str(ref["scenario"]), "params": scenario_params}}
            log.info("oacfw: reference run %s -> %s", ref["name"], out)
            run(spec, out)
        return done

    def write(self, sweep_dir: Path) -> dict[str, Path]:
        from oacfw.reporting.figures import render_figures
        from oacfw.reporting.leaderboard import build
        from oacfw.reporting.summary import summary_markdown
        from oacfw.reporting.publish import write_leaderboard
        from oacfw.reporting.runs import load_runs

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
        emit(summary_markdown(lb), end="")
        emit(f"leaderboard -> {paths['html']}" + (f"; figures -> {sweep_dir / 'figures'}"
                                                  if figures else ""))
        return paths
