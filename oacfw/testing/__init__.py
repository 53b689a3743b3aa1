"""Conformance checks for oacfw plugins, in the spirit of Gymnasium's ``check_env``.

From a plugin's own tests::

    from oacfw.testing import check_controller, check_scenario, check_metric, check_plant

    def test_my_controller_conforms():
        check_controller(MyOAC)          # raises ConformanceError listing what to fix

    @parametrize_installed("controller")  # every installed controller, new ones included
    def test_installed_controllers_conform(kind, name):
        check_plugin(name, kind)

From the shell: ``oacfw-plugins check NAME``.  Each ``check_*`` accepts the plugin class
or its registered name, optional ``params`` (a dict or the ``Params`` instance), and
returns a :class:`Report`; with ``raise_on_failure=True`` (the default) a failed check
raises :class:`~oacfw.errors.ConformanceError` (an ``AssertionError``, so pytest shows it
as a failure) and warnings (e.g. a step slower than the 1 kHz budget) are emitted as
:class:`~oacfw.errors.ConformanceWarning`.  What each check covers is in the module of
its kind: :mod:`oacfw.testing.controllers`, :mod:`~oacfw.testing.scenarios`,
:mod:`~oacfw.testing.plants`, :mod:`~oacfw.testing.metrics`.
"""

from __future__ import annotations

from typing import Any

from oacfw.errors import ConformanceError, ConformanceWarning
from oacfw.registry import KINDS, Registry, default_registry
from oacfw.testing import controllers, metrics, plants, scenarios
from oacfw.testing.report import Finding, Report
from oacfw.testing.scenes import EPISODE_S

_CHECKS = {"controller": controllers.check_controller, "scenario": scenarios.check_scenario,
           "plant": plants.check_plant, "metric": metrics.check_metric}

__all__ = ["ConformanceError", "ConformanceWarning", "Finding", "Report", "check_controller",
           "check_metric", "check_plant", "check_plugin", "check_scenario",
           "installed_plugins", "parametrize_installed"]


def _resolve(kind: str, plugin: type | str, registry: Registry | None) -> type:
    if isinstance(plugin, str):
        # defaults that fail are the params check's finding, not an exception
        return (registry or default_registry()).get(kind, plugin, check_defaults=False).cls
    return plugin


def _check(kind: str, plugin, params, raise_on_failure: bool, registry, **kw) -> Report:
    report = _CHECKS[kind](_resolve(kind, plugin, registry), params, **kw)
    return report.raise_on_failure() if raise_on_failure else report


def check_controller(plugin: type | str, params: Any = None, *, raise_on_failure: bool = True,
                     registry: Registry | None = None, dt: float = 1e-3,
                     timing: bool = True, duration: float = EPISODE_S) -> Report:
    """Check a controller (class or registered name) on probe episodes of ``duration``
    seconds at the rate ``1/dt`` [s]; see :mod:`oacfw.testing.controllers`."""
    return _check("controller", plugin, params, raise_on_failure, registry, dt=dt,
                  timing=timing, duration=duration)


def check_scenario(plugin: type | str, params: Any = None, *, raise_on_failure: bool = True,
                   registry: Registry | None = None, dt: float = 1e-3) -> Report:
    """Check a scenario (class or registered name); see :mod:`oacfw.testing.scenarios`."""
    return _check("scenario", plugin, params, raise_on_failure, registry, dt=dt)


def check_plant(plugin: type | str, params: Any = None, *, raise_on_failure: bool = True,
                registry: Registry | None = None, dt: float = 1e-3) -> Report:
    """Check a plant (class or registered name); see :mod:`oacfw.testing.plants`."""
    return _check("plant", plugin, params, raise_on_failure, registry, dt=dt)


def check_metric(plugin: type | str, params: Any = None, *, raise_on_failure: bool = True,
                 registry: Registry | None = None) -> Report:
    """Check a metric (class or registered name); see :mod:`oacfw.testing.metrics`."""
    return _check("metric", plugin, params, raise_on_failure, registry)


def check_plugin(name: str, kind: str | None = None, params: Any = None, *,
                 raise_on_failure: bool = True, registry: Registry | None = None) -> list[Report]:
    """Check the installed plugin ``name`` of ``kind`` (every kind that has the name when
    ``kind`` is None).

    Raises:
        UnknownPluginError: no installed plugin has that name (with suggestions).
    """
    registry = registry or default_registry()
    kinds = [kind] if kind else [k for k in KINDS if name in registry.names(k)]
    if not kinds:
        registry.get("controller", name)  # raises, naming the known plugins
    return [_check(k, registry.get(k, name, check_defaults=False).cls, params,
                   raise_on_failure, registry) for k in kinds]


def installed_plugins(kind: str | None = None,
                      registry: Registry | None = None) -> list[tuple[str, str]]:
    """``(kind, name)`` of every installed plugin (of ``kind`` if given)."""
    registry = registry or default_registry()
    return [(k, n) for k in ([kind] if kind else KINDS) for n in registry.names(k)]


def parametrize_installed(kind: str | None = None, registry: Registry | None = None):
    """``pytest.mark.parametrize("kind, name", ...)`` over :func:`installed_plugins`, with
    ids ``<kind>:<name>``: a test decorated with it covers plugins installed later too."""
    import pytest

    plugins = installed_plugins(kind, registry)
    return pytest.mark.parametrize("kind, name", plugins, ids=[f"{k}:{n}" for k, n in plugins])
