# oacfw run configuration.  Compose a run with
#   oacfw +controller=<name> +scenario=<name> [plant=<name>] [controller.<param>=<value> ...]
# The `controller`, `scenario` and `plant` groups are generated at start-up from the
# installed plugins (one entry per registered plugin, holding its parameter defaults);
# `oacfw-plugins` lists them.  Plugins validate their parameters with their pydantic model.
defaults:
  - plant: kinematic
  # -m runs on every core (Hydra's joblib launcher, n_jobs=-1, with a lean per-job payload:
  # oacfw/sweep/launch.py; hydra/launcher=joblib for Hydra's own); hydra.launcher.n_jobs=N to
  # limit it, hydra/launcher=basic for one process, ray or submitit_slurm to scale out
  # (docs/sweeps.md)
  - override hydra/launcher: oacfw_joblib
  # Hydra's basic sweeper, composing at sweep scale (oacfw/sweep/compose.py); hydra/sweeper=basic
  # for Hydra's own
  - override hydra/sweeper: oacfw
  - _self_

seed: 0                 # seeds the scenario's random variation (the paper's SRDO/DRDO have none)
control_rate_hz: 1000.0 # control loop rate [Hz]; the plant steps at the same rate
metrics: null           # null = every installed metric, or a list of metric names
save_trace: true        # write trace.npz next to result.json
trace_storage: compact  # trace.npz layout: compact, light or full (oacfw/run/trace_storage.py, docs/sweeps.md)
resume: false           # re-running a sweep into its hydra.sweep.dir: skip complete runs (same config hash)
overwrite: false        # allow writing into a run directory that holds another run's results
view: false             # also write each run's web replay, replay.html in its directory (oacfw-view)

hydra:
  run:  # ${oacfw_stamp:} = time to the microsecond + random suffix: unique per run
    dir: outputs/${oacfw_stamp:}_${controller.name}_${scenario.name}
  sweep:
    dir: multirun/${oacfw_stamp:}
    subdir: ${hydra.job.num}_${controller.name}_${scenario.name}_${plant.name}_s${seed}
  job:
    chdir: false
  # .hydra/ is written by oacfw (oacfw/cli/app.py) once the run has claimed its directory, so a
  # run refused there never overwrites another run's .hydra/ files
  output_subdir: null
  # Written at the end of every --multirun sweep into the sweep directory (oacfw/reporting/callback.py):
  # leaderboard.{md,csv,html}, metrics.csv, runs.csv; figures: true also renders Figs. 6-10.
  callbacks:
    leaderboard:
      _target_: oacfw.reporting.callback.LeaderboardCallback
      figures: false
      expected_controllers: []
      expected_scenarios: []
      title: null
      reference_runs: []
    # after the leaderboard: Hydra ends callbacks in reverse order, so the bar closes
    # first; live progress (a bar on a terminal) and the sweep's exit code (oacfw/sweep/progress.py)
    progress:
      _target_: oacfw.sweep.progress.SweepProgress
      interval_s: 0.5
      bar: null
