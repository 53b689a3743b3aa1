# oacfw run configuration.  Compose a run with
#   oacfw +controller=<name> +scenario=<name> [plant=<name>] [controller.<param>=<value> ...]
# The `controller`, `scenario` and `plant` groups are generated at start-up from the
# installed plugins (one entry per registered plugin, holding its parameter defaults);
# `oacfw-plugins` lists them.  Plugins validate their parameters with their pydantic model.
defaults:
  - plant: kinematic
  - _self_

seed: 0                 # seeds the scenario's random variation (the paper's SRDO/DRDO have none)
control_rate_hz: 1000.0 # control loop rate [Hz]; the plant steps at the same rate
metrics: null           # null = every installed metric, or a list of metric names
save_trace: true        # write trace.npz next to result.json

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d_%H-%M-%S}_${controller.name}_${scenario.name}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${controller.name}_${scenario.name}_${plant.name}_s${seed}
  job:
    chdir: false
  # Written at the end of every --multirun sweep into the sweep directory (oacfw/reporting/callback.py):
  # leaderboard.{md,csv,html}, metrics.csv, runs.csv; figures: true also renders Figs. 6-10.
  callbacks:
    leaderboard:
      _target_: oacfw.reporting.callback.LeaderboardCallback
      figures: false
      expected_controllers: []
      expected_scenarios: []
      title: null
