"""Checks shared by every plugin kind: the class contract and its ``Params`` model.

``Params`` become the plugin's Hydra config group entry (``+controller=<name>`` with
``controller.<field>=...`` overrides, see :func:`oacfw.cli.app.register_configs`), so the
defaults must survive a JSON/OmegaConf round trip, and ``oacfw-plugins show`` prints
each field's description, which must state its unit.
"""

from __future__ import annotations

import inspect
import re
import types
import typing
from typing import Any, Literal

from oacfw.errors import ConfigError
from oacfw.params import PluginParams
from oacfw.registry import KINDS, _NAME
from oacfw.testing.report import Report

_UNIT = re.compile(r"\[[^\]]+\]")


def _is_quantity(annotation: Any) -> bool:
    """Whether a field holds numbers (float/int, possibly in tuples or Optional), which
    need a unit; bool, str and Literal choices do not."""
    if annotation is bool:
        return False
    if annotation in (float, int):
        return True
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return False
    if origin in (typing.Union, types.UnionType, tuple, list, typing.Annotated):
        return any(_is_quantity(a) for a in typing.get_args(annotation) if a is not Ellipsis)
    return False


def check_class(report: Report, cls: type) -> bool:
    """The class is a concrete subclass of its kind's interface with a valid ``name``."""
    base = KINDS[report.kind]
    if not (inspect.isclass(cls) and issubclass(cls, base)):
        report.fail("interface", f"{cls!r} is not a subclass of {base.__module__}."
                    f"{base.__name__}; subclass it")
        return False
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(cls.__abstractmethods__))
        report.fail("interface", f"{cls.__qualname__} does not implement {missing}")
        return False
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not _NAME.match(name):
        report.fail("interface", f"set the class attribute `name` to a string matching "
                    f"{_NAME.pattern} (got {name!r})")
        return False
    if not (cls.__doc__ or "").strip():
        report.warn("docs", f"{cls.__qualname__} has no docstring; state what it implements "
                    "(equations, units, every interpretation made)")
    report.ok("interface")
    return True


def check_params(report: Report, cls: type) -> PluginParams | None:
    """``cls.Params``: a PluginParams model whose defaults validate, survive the config
    round trip, and whose every field has a description with a unit.

    Returns:
        The default parameters, or ``None`` if they cannot be built.
    """
    model = getattr(cls, "Params", None)
    if not (inspect.isclass(model) and issubclass(model, PluginParams)):
        report.fail("params", "`Params` must be a subclass of oacfw.params.PluginParams "
                    f"(got {model!r})")
        return None
    try:
        params = model()
    except Exception as exc:
        report.fail("params", f"Params() without arguments fails ({exc}); give every field "
                    "a default, Hydra composes the run from them")
        return None
    if model.model_config.get("extra") != "forbid":
        report.fail("params", "Params.model_config must keep extra='forbid' (from "
                    "PluginParams) so a misspelt override is an error, not ignored")
    try:
        from omegaconf import OmegaConf

        dumped = params.model_dump(mode="json")
        node = OmegaConf.to_container(OmegaConf.create(dumped), resolve=True)
        again = model.model_validate(node)
        if again != params:
            report.fail("params", f"the defaults change through the config round trip: "
                        f"{params!r} -> {again!r}; use plain field types")
    except Exception as exc:
        report.fail("params", f"the defaults do not survive the Hydra config round trip "
                    f"({type(exc).__name__}: {exc}); use plain field types (float, int, "
                    "str, bool, tuples of them, Literal)")
    for fname, f in model.model_fields.items():
        desc = (f.description or "").strip()
        if not desc:
            report.fail("params_documented", f"field {fname!r} has no description; write "
                        f"Field(..., description=\"what it is [unit]\")")
        elif _is_quantity(f.annotation) and not _UNIT.search(desc):
            report.fail("params_documented", f"field {fname!r}: the description "
                        f"{desc!r} states no unit; end it with the SI unit in brackets, "
                        "e.g. [m], [m/s], [rad], [s], or [1] for a dimensionless number")
    report.ok("params")
    report.ok("params_documented")
    return params


def start(kind: str, cls: type, params: PluginParams | dict[str, Any] | None
          ) -> tuple[Report, PluginParams | None]:
    """A new report for ``cls`` with the class and ``Params`` checks done.

    Returns:
        The report, and the parameters to check with (``params`` validated, or the
        defaults), ``None`` when a failure makes the behavioural checks impossible.
    """
    report = Report(kind, str(getattr(cls, "name", cls)))
    if not check_class(report, cls):
        return report, None
    defaults = check_params(report, cls)
    if defaults is None:
        return report, None
    if params is None:
        return report, defaults
    return report, params if isinstance(params, PluginParams) else cls.Params.model_validate(params)


def construct_failure(report: Report, call: str, exc: Exception) -> str:
    """The ``construct`` check's message for ``call`` (``"Flacco(params, RobotModel(),
    dt=0.001)"``) raising ``exc``: a parameter error says that the plugin needs parameters
    its defaults do not give, and how to check it with them."""
    msg = f"{call} raised {type(exc).__name__}: {exc}"
    if isinstance(exc, ConfigError):
        return (f"{msg}; the plugin needs parameters its defaults do not give: check it with "
                f"them (oacfw-plugins check {report.name} -p KEY=VALUE, or check_plugin("
                f"{report.name!r}, {report.kind!r}, params={{...}}))")
    return f"{msg}; the constructor must accept the interface's arguments"
