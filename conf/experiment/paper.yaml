# @package _global_
# Reproduce the paper: {baseline, flacco, ding, escobedo} x {srdo, drdo}, then write the
# leaderboard and Figs. 6-10 into one folder:
#
#   oacfw -m +experiment=paper
#
# -> paper/<date>_<time>/leaderboard.{md,csv,html}, metrics.csv, runs.csv, figures/fig*.{png,svg}
# and one run directory per combination.  Controllers that are not installed are skipped
# (a warning names them) and appear in the leaderboard as "missing".  Everything else is
# the defaults of the plugins (scenario.duration = 10 s, kinematic plant at 1 kHz);
# ordinary overrides apply to every run, e.g. `plant=pybullet` or `scenario.duration=5`.
hydra:
  sweep:
    dir: paper/${oacfw_stamp:}
  sweeper:
    params:
      +controller: ${oacfw_installed:controller,baseline,flacco,ding,escobedo}
      +scenario: srdo,drdo
  callbacks:
    leaderboard:
      figures: true
      expected_controllers: [baseline, flacco, ding, escobedo]
      expected_scenarios: [srdo, drdo]
      # Fig. 9(a) of the paper is the baseline with no obstacle at all
      reference_runs:
        - {name: baseline_drdo_no_obstacle, controller: baseline, scenario: drdo,
           scenario_params: {obstacle_enabled: false}}
      title: oacfw - reproduction of the paper's experiments
