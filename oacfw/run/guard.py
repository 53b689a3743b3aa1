"""The one place where the non-finite input contract of :mod:`oacfw.types` is applied.

:class:`InputGuard` is called by the runner at every control step on what the scenario,
the controller and the plant hand over; see "Non-finite values" in :mod:`oacfw.types` for
the contract.  The checks use plain-float sums (``sum`` of a list is NaN/inf as soon as
one element is, and a list sum of a few values costs well under a microsecond).
"""

from __future__ import annotations

import math

import numpy as np

from oacfw.errors import NonFiniteError, RunError
from oacfw.types import Obstacles

_isfinite = math.isfinite


class InputGuard:
    """Checks one run's per-step inputs.

    Args:
        controller, scenario, plant: plugin names, for messages.
        n_obstacles: N.

    Attributes:
        hidden_steps: steps at which at least one obstacle was hidden for non-finite data.
        hidden_per_obstacle: shape (N,) int, steps each obstacle was hidden for it.
        first_hidden_step: the first such step (``None`` if none).
    """

    def __init__(self, controller: str, scenario: str, plant: str, n_obstacles: int):
        self.controller, self.scenario, self.plant = controller, scenario, plant
        self.n = n_obstacles
        self._n3, self._n1 = (n_obstacles, 3), (n_obstacles,)
        self.hidden_steps = 0
        self.hidden_per_obstacle = np.zeros(n_obstacles, np.int64)
        self.first_hidden_step: int | None = None

    def obstacles(self, obs: Obstacles, k: int) -> Obstacles:
        """``obs`` itself when it keeps the contract; else a copy that does.

        A row with a non-finite position (any of x, y, z) or radius is made not visible
        (its values are kept: the trace shows what the scenario produced) and counted; a
        velocity row with any non-finite component becomes all NaN (velocity unknown).
        """
        vel = obs.velocity
        try:
            shaped = (obs.position.shape == vel.shape == self._n3
                      and obs.radius.shape == obs.visible.shape == self._n1)
        except AttributeError:  # not arrays
            shaped = False
        if not shaped:
            self._bad_shapes(obs, k)
        pos_ok = _isfinite(sum(obs.position.ravel().tolist()) + sum(obs.radius.tolist()))
        if pos_ok and (_isfinite(sum(vel.ravel().tolist())) or np.isnan(vel).all()):
            return obs
        bad = ~(np.isfinite(obs.position).all(axis=1) & np.isfinite(obs.radius))
        velocity = vel.copy()
        velocity[~np.isfinite(vel).all(axis=1)] = np.nan
        out = Obstacles(obs.position.copy(), velocity, obs.radius.copy(), obs.visible & ~bad)
        if bad.any():
            self.hidden_steps += 1
            self.hidden_per_obstacle += bad
            if self.first_hidden_step is None:
                self.first_hidden_step = k
        return out

    def _bad_shapes(self, obs: Obstacles, k: int) -> None:
        """Raise :class:`RunError` naming the scenario, each field of the wrong shape and the
        shape it must have (N = the scenario's ``n_obstacles``)."""
        n = self.n
        want = {"position": ((n, 3), "[m]"), "velocity": ((n, 3), "[m/s]"),
                "radius": ((n,), "[m]"), "visible": ((n,), "bool")}
        bad = []
        for name, (shape, unit) in want.items():
            got = getattr(getattr(obs, name, None), "shape", None)
            if got != shape:
                what = got if got is not None else type(getattr(obs, name, None)).__name__
                bad.append(f"Obstacles.{name} has shape {what}, expected {shape} {unit}")
        raise RunError(f"scenario {self.scenario} returned obstacles of the wrong shape at step "
                       f"{k}: {'; '.join(bad)} (N = n_obstacles = {n}, one row per obstacle)")

    def reference(self, ref, k: int) -> None:
        """Raise :class:`NonFiniteError` if any field of the task reference is NaN/inf."""
        if _isfinite(sum(ref.position.tolist()) + sum(ref.rotation.ravel().tolist())
                     + sum(ref.linear_velocity.tolist()) + sum(ref.angular_velocity.tolist())):
            return
        for name in ("position", "rotation", "linear_velocity", "angular_velocity"):
            v = np.asarray(getattr(ref, name))
            if not np.isfinite(v).all():
                raise NonFiniteError(f"task reference from scenario {self.scenario}", k,
                                     f"{name}={v.tolist()}")

    def command(self, qd, k: int) -> None:
        """Raise unless ``qd`` is a finite float array of shape (7,)."""
        shape = getattr(qd, "shape", None)
        if shape != (7,):
            raise RunError(
                f"controller {self.controller} returned qd of shape "
                f"{shape if shape is not None else type(qd).__name__} at step {k}; "
                f"ControlOutput.qd must be a float array of shape (7,) [rad/s]")
        if not _isfinite(sum(qd.tolist())):
            raise NonFiniteError(f"joint velocity command from controller {self.controller}",
                                 k, f"qd={qd.tolist()}")

    def state(self, state, k: int) -> None:
        """Raise :class:`NonFiniteError` if the plant's measured state is NaN/inf."""
        if _isfinite(state.t + sum(state.q.tolist()) + sum(state.qd.tolist())):
            return
        raise NonFiniteError(f"robot state from plant {self.plant}", k,
                             f"t={state.t}, q={state.q.tolist()}, qd={state.qd.tolist()}")


__all__ = ["InputGuard"]
