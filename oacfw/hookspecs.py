"""pluggy hook specifications.

A plugin distribution declares an entry point in one of the groups of
:data:`ENTRY_POINT_GROUPS` whose value is a module; the module implements one or more of
these hooks and calls ``register`` once per plugin class::

    # pyproject.toml
    [project.entry-points."oacfw.controllers"]
    my_oac = "my_package.my_oac"

    # my_package/my_oac.py
    import oacfw

    @oacfw.hookimpl
    def oacfw_register_controllers(register):
        register(MyOAC)
"""

from __future__ import annotations

from collections.abc import Callable

import pluggy

PROJECT = "oacfw"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)

#: entry-point group -> plugin kind
ENTRY_POINT_GROUPS = {
    "oacfw.controllers": "controller",
    "oacfw.scenarios": "scenario",
    "oacfw.plants": "plant",
    "oacfw.metrics": "metric",
}


@hookspec
def oacfw_register_controllers(register: Callable[[type], None]) -> None:
    """Register :class:`oacfw.controller.Controller` subclasses."""


@hookspec
def oacfw_register_scenarios(register: Callable[[type], None]) -> None:
    """Register :class:`oacfw.scenario.Scenario` subclasses."""


@hookspec
def oacfw_register_plants(register: Callable[[type], None]) -> None:
    """Register :class:`oacfw.plant.Plant` subclasses."""


@hookspec
def oacfw_register_metrics(register: Callable[[type], None]) -> None:
    """Register :class:`oacfw.metric.Metric` subclasses."""
