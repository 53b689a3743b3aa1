# @package _global_
# suite-v1 at cluster size: the same family instances and controllers as suite-v1.yaml, on
# seeds 0-99 (seeds 0-5 are suite-v1's runs).  Meant for a cluster launcher, e.g.
#
#   oacfw -m +experiment=suite-v1-full hydra/launcher=ray    (or submitit_slurm)
#
# 4 family instances x 100 seeds x every installed controller of the list below, 5 s each
# (the families' defaults), kinematic plant at 1 kHz.  Family instances: approach-v1,
# crossing-v1, pick_place-v1 and crossing-v1 with perception faults (conf/scenario/
# crossing_faults.yaml).  Controllers that are not installed are skipped (a warning names
# them) and shown as "missing".  Writes into suite-v1-full/<date>_<time>.<us>_<random>/: one run directory per
# combination, leaderboard.{md,csv,html} and the paired statistics stats.{md,csv}
# (docs/suite.md).  Changing anything here that changes scores makes it suite-v2.
hydra:
  sweep:
    dir: suite-v1-full/${oacfw_stamp:}  # unique per sweep (oacfw/resolvers.py)
  sweeper:
    params:
      +controller: ${oacfw_installed:controller,baseline,flacco,ding,escobedo,velocity_damper,cbf,oacfw_ref}
      +scenario: approach,crossing,pick_place,crossing_faults
      seed: range(0,100)
  callbacks:
    leaderboard:
      expected_controllers: [baseline, flacco, ding, escobedo, velocity_damper, cbf, oacfw_ref]
      expected_scenarios: [approach, crossing, pick_place]
      title: oacfw suite-v1-full
