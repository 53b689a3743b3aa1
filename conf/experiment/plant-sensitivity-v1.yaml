# @package _global_
# Plant sensitivity, version 1: does the suite's ranking survive physics?
#
#   oacfw -m +experiment=plant-sensitivity-v1
#
# suite-v1's three families (conf/experiment/suite-v1.yaml, their default 5 s episodes) with
# the paper's four controllers on the three simulated plants: kinematic (exact integration),
# pybullet and mujoco (two physics engines on the same URDF), seeds 0-2: 3 families x 4
# controllers x 3 plants x 3 seeds = 108 runs.  Cut from suite-v1's 7 controllers, 4 family
# instances and 6 seeds so that it runs in minutes on 2 shared cores (the README block says
# how long the committed run took): the bootstrap intervals over 3 seeds are
# correspondingly wide.  The whole suite on three plants is
#   oacfw -m +experiment=suite-v1 plant=kinematic,pybullet,mujoco
# Writes into plant-sensitivity-v1/<date>_<time>/ the sweep's leaderboard and statistics; the
# sensitivity report (Kendall's tau of the rankings across plants, per-seed differences of
# the headline metrics between plants, the conclusions that hold or flip) is
#   python -m oacfw.reporting.sensitivity plant-sensitivity-v1/<run>
# and docs/suite.md / README.md's blocks come from it (docs/suite.md, "Plant sensitivity").
hydra:
  sweep:
    dir: plant-sensitivity-v1/${oacfw_stamp:}  # unique per sweep (oacfw/cli/resolvers.py)
  sweeper:
    params:
      +controller: ${oacfw_installed:controller,baseline,flacco,ding,escobedo}
      +scenario: approach,crossing,pick_place
      plant: kinematic,pybullet,mujoco
      seed: 0,1,2
  callbacks:
    leaderboard:
      expected_controllers: [baseline, flacco, ding, escobedo]
      expected_scenarios: [approach, crossing, pick_place]
      title: oacfw plant-sensitivity-v1
