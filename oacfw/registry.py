"""The plugin registry: entry-point discovery through pluggy, lookup with "did you mean"."""

from __future__ import annotations

import importlib.metadata
import inspect
import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from types import ModuleType

import pluggy

from oacfw import hookspecs
from oacfw.controller import Controller
from oacfw.errors import (DuplicatePluginError, PluginDefinitionError, PluginLoadWarning,
                          UnknownPluginError)
from oacfw.metric import Metric
from oacfw.params import PluginParams
from oacfw.plant import Plant
from oacfw.scenario import Scenario

KINDS = {"controller": Controller, "scenario": Scenario, "plant": Plant, "metric": Metric}
_HOOKS = {k: f"oacfw_register_{k}s" for k in KINDS}
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class PluginSpec:
    """A registered plugin.

    Attributes:
        kind: ``controller``, ``scenario``, ``plant`` or ``metric``.
        name: registry name.
        cls: the plugin class.
        distribution: the installed distribution that provides it (``None`` when
            registered directly, e.g. in a test).
        version: that distribution's version.
    """

    kind: str
    name: str
    cls: type
    distribution: str | None = None
    version: str | None = None

    @property
    def origin(self) -> str:
        where = f"{self.cls.__module__}.{self.cls.__qualname__}"
        return f"{where} (from {self.distribution} {self.version})" if self.distribution else where


class Registry:
    """All plugins of one process, by kind and name."""

    def __init__(self) -> None:
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self._plugins: dict[str, dict[str, PluginSpec]] = {k: {} for k in KINDS}
        #: entry point -> error, for entry points that failed to load
        self.broken: dict[str, str] = {}
        #: name clashes seen by a non-strict :meth:`load_entry_points` (first one kept)
        self.duplicates: list[DuplicatePluginError] = []

    # --- registration -----------------------------------------------------------------
    def register(self, kind: str, cls: type, distribution: str | None = None,
                 version: str | None = None) -> PluginSpec:
        """Register one plugin class (validates it and rejects duplicate names)."""
        base = KINDS.get(kind)
        if base is None:
            raise PluginDefinitionError(f"unknown plugin kind {kind!r}; kinds: {', '.join(KINDS)}")
        if not (inspect.isclass(cls) and issubclass(cls, base)):
            raise PluginDefinitionError(
                f"{cls!r} registered as a {kind} is not a subclass of {base.__module__}.{base.__name__}")
        if inspect.isabstract(cls):
            missing = ", ".join(sorted(cls.__abstractmethods__))
            raise PluginDefinitionError(f"{kind} {cls.__qualname__} does not implement {missing}")
        name = getattr(cls, "name", None)
        if not isinstance(name, str) or not _NAME.match(name):
            raise PluginDefinitionError(
                f"{kind} {cls.__qualname__} needs a class attribute `name` matching "
                f"{_NAME.pattern} (got {name!r})")
        params = getattr(cls, "Params", None)
        if not (inspect.isclass(params) and issubclass(params, PluginParams)):
            raise PluginDefinitionError(
                f"{kind} {name}: `Params` must subclass oacfw.params.PluginParams")
        try:
            params()
        except Exception as exc:  # every parameter needs a default
            raise PluginDefinitionError(f"{kind} {name}: Params() without arguments fails: {exc}")
        spec = PluginSpec(kind, name, cls, distribution, version)
        known = self._plugins[kind].get(name)
        if known is not None and known.cls is not cls:
            raise DuplicatePluginError(kind, name, known.origin, spec.origin)
        self._plugins[kind][name] = spec
        return spec

    def add_module(self, module: ModuleType, distribution: str | None = None,
                   version: str | None = None) -> None:
        """Register a module of hook implementations and call its register hooks.

        The hooks are called through pluggy for this module only, so every plugin is
        attributed to the distribution that declared the entry point.
        """
        if self.pm.is_registered(module):
            return
        self.pm.register(module, name=module.__name__)
        others = [p for p in self.pm.get_plugins() if p is not module]
        for kind, hook in _HOOKS.items():
            def register(cls: type, kind: str = kind) -> None:
                self.register(kind, cls, distribution, version)
            self.pm.subset_hook_caller(hook, remove_plugins=others)(register=register)

    def load_entry_points(self, strict: bool = True) -> None:
        """Import every module declared in the ``oacfw.*`` entry-point groups.

        A module that fails to import or to register is recorded in :attr:`broken` and
        reported with a :class:`~oacfw.errors.PluginLoadWarning`: one broken third-party
        plugin must not make every other plugin unusable.  Duplicate names raise
        :class:`~oacfw.errors.DuplicatePluginError` (``strict``), or are recorded in
        :attr:`duplicates` (``strict=False``, for listing what is installed).
        """
        for group in hookspecs.ENTRY_POINT_GROUPS:
            for ep in importlib.metadata.entry_points(group=group):
                dist = ep.dist
                where = (f"{ep.name} = {ep.value} (group {group}, distribution "
                         f"{f'{dist.name} {dist.version}' if dist else '?'})")
                try:
                    module = ep.load()
                    if not isinstance(module, ModuleType):
                        raise PluginDefinitionError(
                            f"the entry point must name a module implementing oacfw hooks, "
                            f"got {type(module).__name__}")
                    self.add_module(module, dist.name if dist else None,
                                    dist.version if dist else None)
                except DuplicatePluginError as exc:
                    if strict:
                        raise
                    self.duplicates.append(exc)
                except Exception as exc:
                    self.broken[where] = f"{type(exc).__name__}: {exc}"
                    warnings.warn(f"oacfw plugin {where} failed to load and is skipped: "
                                  f"{self.broken[where]}", PluginLoadWarning, stacklevel=2)

    def problems(self) -> list[str]:
        """One line per plugin that failed to load or clashes with another (for CLIs)."""
        return ([f"plugin {w} failed to load and is skipped: {e}" for w, e in self.broken.items()]
                + [str(d) for d in self.duplicates])

    # --- lookup -----------------------------------------------------------------------
    def get(self, kind: str, name: str) -> PluginSpec:
        """The plugin ``name`` of ``kind``; raises UnknownPluginError with suggestions."""
        try:
            return self._plugins[kind][name]
        except KeyError:
            err = UnknownPluginError(kind, name, self._plugins.get(kind, {}))
            if self.broken:
                err.args = (err.args[0] + " These entry points failed to load: " + "; ".join(
                    f"{k}: {v}" for k, v in self.broken.items()),)
            raise err from None

    def names(self, kind: str) -> list[str]:
        return sorted(self._plugins[kind])

    def __iter__(self) -> Iterator[PluginSpec]:
        for kind in KINDS:
            yield from self._plugins[kind].values()


_default: Registry | None = None


def default_registry() -> Registry:
    """The process-wide registry, loaded from entry points on first use."""
    global _default
    if _default is None:
        reg = Registry()
        reg.load_entry_points()
        _default = reg
    return _default
