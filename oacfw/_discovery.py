"""What the registry found in the installed distributions, and why an entry point gave
nothing: the per-entry-point account behind ``oacfw-plugins list --verbose`` and the hints
of an unknown-name error."""

from __future__ import annotations

import difflib
import importlib.metadata
from dataclasses import dataclass, field
from types import ModuleType

from oacfw import hookspecs

_HOOK_NAMES = [n for n in dir(hookspecs) if n.startswith("oacfw_register_")]
_IMPL_MARK = f"{hookspecs.PROJECT}_impl"  # the attribute @oacfw.hookimpl sets (pluggy)


@dataclass
class EntryPointInfo:
    """One declared entry point and what became of it.

    Attributes:
        group: its entry-point group (one of :data:`oacfw.hookspecs.ENTRY_POINT_GROUPS`, or
            a near miss of one).
        name, value: ``name = value`` as declared.
        distribution: ``"<name> <version>"`` of the declaring distribution (``"?"`` unknown).
        registered: ``"<kind> <name>"`` of every plugin it registered.
        problem: why it registered nothing or was skipped (``None`` when it registered).
    """

    group: str
    name: str
    value: str
    distribution: str
    registered: list[str] = field(default_factory=list)
    problem: str | None = None

    @property
    def where(self) -> str:
        return (f"{self.name} = {self.value} (group {self.group}, distribution "
                f"{self.distribution})")


_NAME_VERSION: dict[str, tuple[str, str]] = {}


def name_version(ep: importlib.metadata.EntryPoint) -> tuple[str, str] | None:
    """``(name, version)`` of the distribution declaring ``ep`` (``None`` unknown), its
    metadata parsed once per distribution (each ``Distribution.name`` or ``.version``
    parses the whole METADATA file again: most of a CLI's start-up with many plugins)."""
    dist = ep.dist
    if dist is None:
        return None
    key = str(getattr(dist, "_path", ""))
    if not key:  # not a distribution on disk: nothing to cache it by
        return dist.name, dist.version
    if key not in _NAME_VERSION:
        md = dist.metadata
        _NAME_VERSION[key] = (md["Name"], md["Version"])
    return _NAME_VERSION[key]


def distribution_label(ep: importlib.metadata.EntryPoint) -> str:
    nv = name_version(ep)
    return f"{nv[0]} {nv[1]}" if nv else "?"


def near_miss_groups(every=None) -> list[EntryPointInfo]:
    """Entry points declared in a group that is close to, but not, one oacfw reads
    (``oacfw.controller``, ``oacfw_metrics``, ``oafcw.scenarios``...), among ``every``
    (``importlib.metadata.entry_points()`` when not given)."""
    groups = list(hookspecs.ENTRY_POINT_GROUPS)
    found = []
    every = importlib.metadata.entry_points() if every is None else every
    near = {g: difflib.get_close_matches(g.lower(), groups, n=1, cutoff=0.8)
            for g in sorted(every.groups) if g not in hookspecs.ENTRY_POINT_GROUPS}
    for ep in (ep for g, close in near.items() if close for ep in every.select(group=g)):
        close = near[ep.group]
        if close:
            found.append(EntryPointInfo(
                ep.group, ep.name, ep.value, distribution_label(ep),
                problem=f"group {ep.group!r} is not one oacfw reads, so the module is never "
                f"imported: did you mean {close[0]!r}? (the groups: {', '.join(groups)})"))
    return found


def why_nothing(module: ModuleType) -> str:
    """Why a module that was imported and registered registered no plugin."""
    unmarked, unknown = [], []
    for attr in dir(module):
        obj = getattr(module, attr, None)
        if not callable(obj):
            continue
        if attr in _HOOK_NAMES and not hasattr(obj, _IMPL_MARK):
            unmarked.append(attr)
        elif attr not in _HOOK_NAMES and hasattr(obj, _IMPL_MARK):
            close = difflib.get_close_matches(attr, _HOOK_NAMES, n=1, cutoff=0.6)
            unknown.append(f"{attr} (did you mean {close[0]}?)" if close else attr)
    if unmarked:
        return (f"it defines {', '.join(unmarked)} without the @oacfw.hookimpl decorator, "
                f"so pluggy does not see {'it' if len(unmarked) == 1 else 'them'}")
    if unknown:
        return (f"its @oacfw.hookimpl function {', '.join(unknown)} is not an oacfw hook "
                f"(the hooks: {', '.join(_HOOK_NAMES)})")
    hooks = [n for n in _HOOK_NAMES if hasattr(getattr(module, n, None), _IMPL_MARK)]
    if hooks:
        return f"its hook {', '.join(hooks)} ran but never called register(SomeClass)"
    return f"it implements none of the hooks {', '.join(_HOOK_NAMES)}"
