# @package _global_
# The oacfw benchmark suite, version 1: the fixed set of runs that defines the leaderboard.
#
#   oacfw -m +experiment=suite-v1
#
# 4 family instances x 6 seeds x every installed controller of the list below, 5 s each
# (the families' defaults), kinematic plant at 1 kHz.  Family instances: approach-v1,
# crossing-v1, pick_place-v1 and crossing-v1 with perception faults (conf/scenario/
# crossing_faults.yaml).  Controllers that are not installed are skipped (a warning names
# them) and shown as "missing".  Writes into suite-v1/<date>_<time>.<us>_<random>/: one run directory per
# combination, leaderboard.{md,csv,html} and the paired statistics stats.{md,csv}
# (docs/suite.md).  Changing anything here that changes scores makes it suite-v2.
hydra:
  sweep:
    dir: suite-v1/${oacfw_stamp:}  # unique per sweep (oacfw/resolvers.py)
  sweeper:
    params:
      +controller: ${oacfw_installed:controller,baseline,flacco,ding,escobedo,velocity_damper,cbf,oacfw_ref}
      +scenario: approach,crossing,pick_place,crossing_faults
      seed: 0,1,2,3,4,5
  callbacks:
    leaderboard:
      expected_controllers: [baseline, flacco, ding, escobedo, velocity_damper, cbf, oacfw_ref]
      expected_scenarios: [approach, crossing, pick_place]
      title: oacfw suite-v1
