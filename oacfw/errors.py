"""One exception hierarchy for oacfw; every error carries the data that explains it."""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from typing import Any


class OacfwError(Exception):
    """Base class of every error raised by oacfw on purpose.

    Every one survives pickling (a worker process, joblib, Ray, ``multiprocessing``) with its
    message and attributes, although most constructors take other arguments than the
    message they build: Python's default would call the constructor with the message alone
    and raise a ``TypeError`` in place of the error.
    """

    def __reduce__(self):
        return _rebuild, (type(self), self.args, self.__dict__)


def _rebuild(cls: type, args: tuple, state: dict) -> OacfwError:
    """An ``OacfwError`` of type ``cls`` with ``args`` and attributes ``state``, made
    without its constructor (:meth:`OacfwError.__reduce__`)."""
    err = cls.__new__(cls, *args)
    err.args = args
    err.__dict__.update(state)
    return err


class ConfigError(OacfwError):
    """A run was configured wrongly (unknown plugin, bad parameter...)."""


class UnknownPluginError(ConfigError, LookupError):
    """A plugin name that no installed distribution registered.

    Attributes:
        kind: plugin kind (``controller``, ``scenario``, ``plant`` or ``metric``).
        name: the name asked for.
        choose_with: the syntax that chooses one (default ``+<kind>=<name>``), shown with
            the suggestion filled in.
        known: the registered names of that kind.
        suggestions: the closest known names (possibly empty).
    """

    def __init__(self, kind: str, name: str, known: Iterable[str],
                 choose_with: str | None = None):
        self.kind, self.name = kind, name
        self.known = sorted(known)
        self.suggestions = difflib.get_close_matches(str(name), self.known, n=3, cutoff=0.5)
        how = choose_with or ("metrics=[<name>,...]" if kind == "metric" else f"+{kind}=<name>")
        hint = ""
        if self.suggestions:  # the override to type, when the syntax has a <name> slot
            use = how.replace("<name>", self.suggestions[0]) if "<name>" in how else ""
            hint = f" Did you mean {self.suggestions[0]!r}?" + (f" Use {use}." if use else "")
        listing = ", ".join(self.known) if self.known else "(none installed)"
        super().__init__(
            f"Unknown {kind} {name!r}.{hint} Known {kind}s: {listing}. "
            f"Choose with {how}; `oacfw-plugins` lists every installed plugin "
            f"and the distribution that provides it."
        )


class DuplicatePluginError(OacfwError):
    """Two plugins of the same kind registered the same name."""

    def __init__(self, kind: str, name: str, first: str, second: str):
        self.kind, self.name, self.first, self.second = kind, name, first, second
        super().__init__(
            f"Two {kind} plugins are named {name!r}: {first} and {second}. "
            f"Plugin names must be unique per kind; uninstall or rename one of them."
        )


class ValueNameClashError(DuplicatePluginError):
    """Two metric plugins declare a scalar of the same name (``RunResult.metrics`` holds
    one value per name, so one of them would silently replace the other).

    Attributes:
        value: the scalar name both declare.
        metrics: the two metric plugins' names.
    """

    def __init__(self, value: str, first: str, second: str, metrics: tuple[str, str]):
        self.value, self.metrics = value, metrics
        OacfwError.__init__(
            self, f"Two metric plugins produce the value {value!r}: {first} and {second}. "
            f"Value names must be unique across metrics (RunResult.metrics has one value per "
            f"name); rename the value in one of them, or uninstall one.")
        self.kind, self.name, self.first, self.second = "metric", value, first, second


class PluginDefinitionError(OacfwError):
    """A plugin class does not follow its interface (missing name, bad Params...)."""


#: how a field that the parameter model does not have is described (oacfw.params)
UNKNOWN = "unknown parameter"


class JointRule(str):
    """What a rule on several fields together allows (a model validator's message, e.g.
    ``d_0l < d_0u``): a :class:`ParameterError` states such fields as "invalid together",
    and fields that each fail the same per-field check as "invalid, each"."""


class ParameterError(ConfigError, ValueError):
    """A plugin parameter failed validation.

    Attributes:
        plugin: ``"<kind> <name>"`` of the plugin whose parameters failed.
        problems: one ``(field, value, allowed)`` triple per failing field; ``field`` is the
            dotted Hydra path (e.g. ``controller.mu``).
    """

    def __init__(self, plugin: str, problems: Sequence[tuple[str, Any, str]]):
        self.plugin = plugin
        self.problems = list(problems)
        parts, k = [], 0
        while k < len(self.problems):  # fields failing one cross-field rule: stated once
            n = next((i for i, p in enumerate(self.problems[k:]) if p[2] != self.problems[k][2]),
                     len(self.problems) - k)
            group = self.problems[k:k + n]
            given = ", ".join(f"{f}={v!r}" for f, v, _ in group)
            if n > 1 and group[0][2].startswith(UNKNOWN):  # unknown names: none depends on another
                parts.append(f"{given} are invalid: {UNKNOWN}s{group[0][2][len(UNKNOWN):]}")
            elif n > 1 and not isinstance(group[0][2], JointRule):  # each fails on its own
                parts.append(f"{given} are invalid, each: {group[0][2]}")
            else:
                parts.append(f"{given} {'is' if n == 1 else 'are'} invalid"
                             f"{'' if n == 1 else ' together'}: {group[0][2]}")
            k += n
        super().__init__(f"Bad parameter for {plugin}: {'; '.join(parts)}.")


class ScenarioSamplingError(ConfigError):
    """A seeded scenario family found no feasible instance within its draws (its ranges
    admit none, or too few), or was used before :meth:`~oacfw.scenario.Scenario.reset`."""


class RunDirectoryInUseError(ConfigError):
    """A run directory already belongs to another run (its results, or a run in progress).

    Attributes:
        path: the run directory.
        holder: the run id that owns it (``None`` if unknown).
    """

    def __init__(self, path, holder: str | None, message: str):
        self.path, self.holder = path, holder
        super().__init__(message)


class RunError(OacfwError):
    """An episode could not be run to its end (plant failure, controller exception...)."""


class RunDirectoryError(RunError):
    """A run directory cannot be created or written (read-only, disk full, no permission).

    Attributes:
        path: the directory.
    """

    def __init__(self, path, message: str):
        self.path = path
        super().__init__(message)


class RobotError(RunError):
    """A real robot (or its connection) failed: refused, reflex, lost connection."""


class NonFiniteError(RunError):
    """A NaN or inf where the input contract of :mod:`oacfw.types` forbids one.

    Attributes:
        source: what produced it (``"scenario drdo reference"``, ``"plant kinematic state"``,
            ``"controller flacco command"``).
        step: the control step at which it appeared.
    """

    def __init__(self, source: str, step: int, detail: str):
        self.source, self.step = source, step
        super().__init__(f"non-finite {source} at step {step}: {detail}")


class TraceError(OacfwError):
    """A trace file is missing, corrupt or of an unknown version."""


class ConformanceError(OacfwError, AssertionError):
    """A plugin failed :mod:`oacfw.testing`'s conformance checks.

    An ``AssertionError`` too, so pytest reports it as a test failure.

    Attributes:
        report: the :class:`oacfw.testing.Report` with every finding.
    """

    def __init__(self, report: Any):
        self.report = report
        super().__init__(report.format())


class ConformanceWarning(UserWarning):
    """A conformance finding that is not a failure (e.g. a step slower than the budget)."""


class PluginLoadWarning(UserWarning):
    """An installed plugin module failed to import or to register and was skipped."""
