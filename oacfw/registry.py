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
from oacfw._discovery import (EntryPointInfo, distribution_label, name_version, near_miss_groups,
                              why_nothing)
from oacfw.controller import Controller
from oacfw.errors import (DuplicatePluginError, PluginDefinitionError, PluginLoadWarning,
                          UnknownPluginError, ValueNameClashError)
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
        #: metric scalar name -> the metric that declares it (blocked metrics included)
        self._values: dict[str, PluginSpec] = {}
        #: entry point -> error, for entry points that failed to load
        self.broken: dict[str, str] = {}
        #: (kind, name) -> the clash that makes the name unusable (a non-strict load)
        self.blocked: dict[tuple[str, str], DuplicatePluginError] = {}
        #: every entry point seen by :meth:`load_entry_points`, near-miss groups included
        self.entry_points: list[EntryPointInfo] = []
        self._strict = True
        self._registered: list[str] = []  # what the module being added registers
        self._by_module: dict[str, list[str]] = {}  # module name -> what it registered
        #: specs whose ``Params()`` validated (in :meth:`get`: building a model's validator
        #: is most of loading a plugin module, and listing the plugins needs none)
        self._defaults_valid: set[PluginSpec] = set()

    @property
    def duplicates(self) -> list[DuplicatePluginError]:
        """The clashes of a non-strict :meth:`load_entry_points`, each once."""
        return list({id(e): e for e in self.blocked.values()}.values())

    # --- registration -----------------------------------------------------------------
    def register(self, kind: str, cls: type, distribution: str | None = None,
                 version: str | None = None) -> PluginSpec:
        """Register one plugin class (validates it and rejects duplicate names).

        Every parameter must have a default; whether the defaults validate is checked when
        the plugin is first looked up (:meth:`get`), with the same error.
        """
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
        required = [f for f, info in params.model_fields.items() if info.is_required()]
        if required:  # every parameter needs a default; their values are checked in get()
            raise PluginDefinitionError(f"{kind} {name}: Params() without arguments fails: "
                                        f"no default for {', '.join(required)}")
        spec = PluginSpec(kind, name, cls, distribution, version)
        known = self._plugins[kind].get(name)
        if known is not None and known.cls is cls:
            return known
        if known is not None or (kind, name) in self.blocked:
            first = known.origin if known else self.blocked[kind, name].first
            self._clash(DuplicatePluginError(kind, name, first, spec.origin), [(kind, name)])
            return spec
        if kind == "metric" and not self._values_unique(spec):
            return spec
        self._plugins[kind][name] = spec
        if kind == "metric":
            self._values.update({s.name: spec for s in cls.scalars})
        return spec

    def _values_unique(self, spec: PluginSpec) -> bool:
        """Whether the metric's scalar names are free; a clash raises or blocks both."""
        for s in spec.cls.scalars:
            other = self._values.get(s.name)
            if other is not None and other.name != spec.name:
                err = ValueNameClashError(s.name, f"metric {other.name} ({other.origin})",
                                          f"metric {spec.name} ({spec.origin})",
                                          (other.name, spec.name))
                self._clash(err, [("metric", other.name), ("metric", spec.name)])
                return False
        return True

    def _clash(self, err: DuplicatePluginError, names: list[tuple[str, str]]) -> None:
        """Strict: raise ``err``.  Otherwise make ``names`` unusable (a lookup raises
        ``err``, naming both origins); every other plugin stays usable."""
        if self._strict:
            raise err
        for key in names:
            self._plugins[key[0]].pop(key[1], None)
            self.blocked.setdefault(key, err)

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
                spec = self.register(kind, cls, distribution, version)
                self._registered.append(f"{kind} {spec.name}")
            self.pm.subset_hook_caller(hook, remove_plugins=others)(register=register)

    def load_entry_points(self, strict: bool = True) -> None:
        """Import every module declared in the ``oacfw.*`` entry-point groups.

        A module that fails to import or to register is recorded in :attr:`broken` and
        reported with a :class:`~oacfw.errors.PluginLoadWarning`: one broken third-party
        plugin must not make every other plugin unusable.  A duplicate plugin name, or a
        metric value name declared twice, raises :class:`~oacfw.errors.DuplicatePluginError`
        (``strict``), or makes only the clashing names unusable, recorded in
        :attr:`blocked` (``strict=False``).  Every entry point, what it registered and why
        one registered nothing (a near-miss group, a hook without ``@oacfw.hookimpl``) is
        in :attr:`entry_points`.
        """
        self._strict = strict
        try:
            every = importlib.metadata.entry_points()  # one scan of the installed ones
            for group in hookspecs.ENTRY_POINT_GROUPS:
                for ep in every.select(group=group):
                    self._load(ep, group)
            self.entry_points += near_miss_groups(every)
        finally:
            self._strict = True
        for info in self.entry_points:
            if info.problem:
                warnings.warn(f"oacfw plugin {info.where} registered nothing: {info.problem}",
                              PluginLoadWarning, stacklevel=2)
        for err in self.duplicates:
            warnings.warn(str(err), PluginLoadWarning, stacklevel=2)

    def _load(self, ep: importlib.metadata.EntryPoint, group: str) -> None:
        dist = name_version(ep)
        info = EntryPointInfo(group, ep.name, ep.value, distribution_label(ep))
        self.entry_points.append(info)
        self._registered = info.registered
        try:
            module = ep.load()
            if not isinstance(module, ModuleType):
                raise PluginDefinitionError(
                    f"the entry point must name a module implementing oacfw hooks, "
                    f"got {type(module).__name__}")
            if module.__name__ in self._by_module:  # declared twice: registered the first time
                info.registered += self._by_module[module.__name__]
            self.add_module(module, *(dist or (None, None)))
            self._by_module.setdefault(module.__name__, info.registered)
        except DuplicatePluginError:
            raise  # strict
        except Exception as exc:
            self.broken[info.where] = f"{type(exc).__name__}: {exc}"
            warnings.warn(f"oacfw plugin {info.where} failed to load and is skipped: "
                          f"{self.broken[info.where]}", PluginLoadWarning, stacklevel=3)
            return
        finally:
            self._registered = []
        if not info.registered:
            info.problem = why_nothing(module)

    def problems(self) -> list[str]:
        """One line per plugin that failed to load, registered nothing or clashes with
        another (for CLIs)."""
        clash = " The clashing name is unusable until then; every other plugin works."
        return ([f"plugin {w} failed to load and is skipped: {e}" for w, e in self.broken.items()]
                + [f"plugin {i.where} registered nothing: {i.problem}"
                   for i in self.entry_points if i.problem]
                + [str(d) + clash for d in self.duplicates])

    # --- lookup -----------------------------------------------------------------------
    def get(self, kind: str, name: str, choose_with: str | None = None, *,
            check_defaults: bool = True) -> PluginSpec:
        """The plugin ``name`` of ``kind``; raises UnknownPluginError with suggestions, in
        the syntax ``choose_with`` (default ``+<kind>=<name>``) of the command asking;
        raises PluginDefinitionError if the plugin's ``Params()`` fails to validate
        (:func:`check_plugin_defaults`; not checked with ``check_defaults=False``)."""
        try:
            spec = self._plugins[kind][name]
        except KeyError:
            if (kind, name) in self.blocked:
                raise self.blocked[kind, name] from None
            err = UnknownPluginError(kind, name, self._plugins.get(kind, {}), choose_with)
            err.args = (err.args[0] + self.hints(kind),)
            raise err from None
        if check_defaults and spec not in self._defaults_valid:
            check_plugin_defaults(spec)
            self._defaults_valid.add(spec)
        return spec

    def hints(self, kind: str | None = None) -> str:
        """Why a plugin of ``kind`` (any kind: ``None``) may be missing: entry points that
        failed to load, registered nothing, or sit in a near-miss group ("" if none)."""
        groups = [g for g, k in hookspecs.ENTRY_POINT_GROUPS.items() if kind in (None, k)]
        empty = [i for i in self.entry_points if i.problem and any(
            i.group == g or f"{g!r}?" in i.problem for g in groups)]
        out = ""
        if self.broken:
            out += " These entry points failed to load: " + "; ".join(
                f"{k}: {v}" for k, v in self.broken.items())
        if empty:
            out += " These entry points registered nothing: " + "; ".join(
                f"{i.where}: {i.problem}" for i in empty) + "."
        return out

    def names(self, kind: str) -> list[str]:
        """The usable names of ``kind`` (a clashing name is in :attr:`blocked` instead)."""
        return sorted(self._plugins[kind])

    def __iter__(self) -> Iterator[PluginSpec]:
        for kind in KINDS:
            yield from self._plugins[kind].values()


def check_plugin_defaults(spec: PluginSpec) -> None:
    """Raise PluginDefinitionError naming each default of ``spec``'s ``Params`` that fails
    its own field's rules (``Params()`` without arguments must validate)."""
    import pydantic

    from oacfw.params import problems_of

    try:
        spec.cls.Params()
    except pydantic.ValidationError as exc:
        why = "; ".join(f"the default {f}={v!r} is invalid: {a}"
                        for f, v, a in problems_of(spec.cls.Params, exc))
    except Exception as exc:
        why = f"{type(exc).__name__}: {exc}"
    else:
        return
    raise PluginDefinitionError(
        f"{spec.kind} {spec.name}: Params() without arguments fails: {why}") from None


_default: Registry | None = None


def default_registry() -> Registry:
    """The process-wide registry, loaded from entry points on first use."""
    global _default
    if _default is None:
        reg = Registry()
        reg.load_entry_points(strict=False)
        _default = reg
    return _default
