"""Benchmark fixtures (run with ``pytest benchmarks --benchmark-enable``)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from oacfw.registry import default_registry
from oacfw.robot import RobotModel
from oacfw.types import RobotState


@pytest.fixture(scope="session")
def registry():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return default_registry()


def make_step(registry, controller: str, scenario: str = "drdo", t: float = 3.0, **cparams):
    """A controller reset on a scenario, and the inputs of its step at time ``t``."""
    sc_cls = registry.get("scenario", scenario).cls
    sc = sc_cls(sc_cls.Params())
    q0 = sc.initial_configuration(RobotModel())
    c_cls = registry.get("controller", controller).cls
    ctrl = c_cls(c_cls.Params(**cparams), RobotModel(), 1e-3)
    state = RobotState(t, q0, np.zeros(7))
    obs = sc.obstacles(t)
    ctrl.reset(state, obs)
    return ctrl, state, obs, sc.reference(t)
