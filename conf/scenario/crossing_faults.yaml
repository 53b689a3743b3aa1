# The `crossing` family with perception faults (dropouts, noise, late detection): a family
# instance of the suite (conf/experiment/suite-v1.yaml).  `+scenario=crossing_faults`.
defaults:
  - crossing
  - _self_

perception_faults: true
