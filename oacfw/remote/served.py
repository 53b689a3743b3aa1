"""Any installed oacfw controller as a remote :class:`~oacfw.remote.server.Session`.

``python -m oacfw.remote serve --controller flacco --endpoint unix:///tmp/flacco.sock``
serves the registered controller ``flacco``: one instance per connection, built with the
parameters oacfw sends in HELLO (``controller.params``; validated by the controller's own
``Params``), a :class:`~oacfw.robot.RobotModel` of its own, and the control period.  It
computes exactly what the in-process controller computes from the same inputs (the wire
carries float64 bit for bit), so a served controller's commands, diagnostics and metrics
are those of the in-process one (``tests/test_remote.py`` checks a full DRDO episode).
"""

from __future__ import annotations

import importlib.metadata

from oacfw.model.robot import RobotModel
from oacfw.params import validate_params
from oacfw.registry import Registry, default_registry
from oacfw.remote.server import Command, Session, StepInput
from oacfw.types import Obstacles, RobotState


def served_controller(name: str, registry: Registry | None = None) -> type[Session]:
    """A :class:`Session` class serving the installed controller ``name``.

    Raises:
        UnknownPluginError: no controller of that name is installed (with suggestions).
    """
    spec = (registry or default_registry()).get("controller", name, "--controller <name>")
    version = spec.version or importlib.metadata.version("oacfw")

    class Served(Session):
        __doc__ = f"The oacfw controller {name!r} served over the remote protocol."

        def __init__(self, params: dict, dt: float):
            super().__init__(params, dt)
            par = validate_params(spec.cls.Params, params, "controller.params",
                                  f"controller {name}")
            self.controller = spec.cls(par, RobotModel(), dt)

        def describe(self) -> tuple[str, str]:
            return f"oacfw:{name}", version

        def reset(self, state: RobotState, obstacles: Obstacles) -> int:
            self.controller.reset(state, obstacles)
            return self.controller.max_control_points

        def step(self, inp: StepInput, out: Command) -> None:
            out.put(self.controller.step(inp.state, inp.obstacles, inp.reference))

    Served.__name__ = Served.__qualname__ = f"Served_{name}"
    return Served
