"""The model layer: the Panda's kinematics (:mod:`~oacfw.model.robot`, Pinocchio), distances
between its capsules and obstacles (:mod:`~oacfw.model.distance`, coal) and the QP workspace
(:mod:`~oacfw.model.qp`, PIQP).  Imports only the base contracts (types, errors)."""
