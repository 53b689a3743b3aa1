"""Plugin parameter models: every plugin declares one, with defaults, units and bounds."""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping
from typing import Any

import pydantic
from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator
from pydantic.fields import FieldInfo

from oacfw.errors import UNKNOWN, JointRule, ParameterError


class PluginParams(BaseModel):
    """Base class of every plugin's parameter model.

    Subclasses declare fields with ``pydantic.Field(default, ge=..., description="... [unit]")``.
    Models are frozen (a run's parameters never change while it runs) and reject unknown
    fields, so a typo in ``controller.rhoo=0.3`` is an error rather than a silent default.
    Values are parsed strictly enough that ``"abc"`` for a float fails, but ``"0.3"`` from a
    command line is accepted.  A number given is finite: NaN never (``scenario.start_angle=
    nan`` would make every pose NaN), and +-inf only in a field whose default holds an inf
    itself (a threshold that is off by default, e.g. ``cbf``'s ``d_detect``); the check
    reaches into tuples and lists, and leaves the plugin's own defaults alone.
    A model's validator is built when it first validates (pydantic's ``defer_build``):
    importing the plugins, e.g. to list them, builds none.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True, defer_build=True)

    @field_validator("*", mode="after")
    @classmethod
    def _finite(cls, value: Any, info: ValidationInfo) -> Any:
        default = field_default(cls.model_fields[info.field_name])
        numbers = list(_floats(value))
        if not numbers or all(math.isfinite(x) for x in numbers) or _same(value, default):
            return value
        if any(math.isnan(x) for x in numbers):
            raise ValueError("NaN is not a number a parameter can take")
        if not any(math.isinf(x) for x in _floats(default)):
            raise ValueError("an infinite value is allowed only where the default is one")
        return value


def _floats(value: Any):
    """The floats in ``value``: itself, or those in its tuples and lists (not in dicts: a
    dict parameter is passed on as it is, e.g. a remote client's own parameters)."""
    if isinstance(value, float):
        yield value
    elif isinstance(value, (tuple, list)):
        for v in value:
            yield from _floats(v)


def _same(a: Any, b: Any) -> bool:
    """Whether ``a`` holds the floats of ``b``, NaN equal to NaN (the default given back)."""
    fa, fb = list(_floats(a)), list(_floats(b))
    return len(fa) == len(fb) and all(
        x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(fa, fb))


def field_bounds(field: FieldInfo) -> str:
    """A field's numeric bounds as text, e.g. ``"> 0.0 and <= 5.0"`` (``""`` if none)."""
    parts = []
    for meta in field.metadata:
        for attr, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
            val = getattr(meta, attr, None)
            if val is not None:
                parts.append(f"{sym} {val}")
    return " and ".join(parts)


def field_default(field: FieldInfo) -> Any:
    """The value a field gets when it is not given: its ``default``, or what its
    ``default_factory`` makes (pydantic's ``PydanticUndefined`` for a required field)."""
    try:
        return field.get_default(call_default_factory=True)
    except TypeError:  # a factory that takes the other fields' values
        return field.default


def type_name(annotation: Any) -> str:
    """A field's type as a user writes it, generics with their arguments:
    ``float``, ``tuple[float, float, float]``, ``Literal['position', 'pose']``,
    ``dict[str, Any]``, ``str | list[str] | None``."""
    if getattr(annotation, "__args__", None) is None and hasattr(annotation, "__name__"):
        return annotation.__name__
    return str(annotation).replace("typing.", "")


def _owner(model: type[BaseModel], loc: tuple) -> type[BaseModel]:
    """The model that holds the field at ``loc``: ``model`` itself, or the nested model
    that ``loc[:-1]`` leads to (``("controller", "command")`` of a run configuration: its
    ``controller`` model's)."""
    for part in loc[:-1]:
        field = model.model_fields.get(str(part))
        ann = getattr(field, "annotation", None)
        if not (isinstance(ann, type) and issubclass(ann, BaseModel)):
            break
        model = ann
    return model


def _allowed(model: type[BaseModel], loc: tuple, err: Mapping[str, Any]) -> str:
    """Describe what the failing field accepts: the pydantic message plus its bounds."""
    msg = err.get("msg", "invalid value")
    if err.get("type") == "value_error":  # a validator's own message, without pydantic's tag
        msg = msg.removeprefix("Value error, ")
    given = err.get("input")
    if isinstance(given, float) and math.isnan(given):  # (a bound's message would mislead)
        msg = "NaN is not a number a parameter can take"
    field = model.model_fields.get(str(loc[0])) if loc else None
    if err.get("type") == "extra_forbidden":
        known = list(_owner(model, loc).model_fields)
        near = difflib.get_close_matches(str(loc[-1]) if loc else "", known, 1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        return f"{UNKNOWN}; {hint}known parameters: {', '.join(sorted(known))}"
    if field is None:
        return msg
    bounds = field_bounds(field)
    allowed = f"{msg}; expected {type_name(field.annotation)}" + (f" {bounds}" if bounds else "")
    if field.description:
        allowed += f" ({field.description})"
    return allowed


def validate_params(
    model: type[PluginParams], values: Mapping[str, Any] | None, prefix: str, plugin: str
) -> PluginParams:
    """Validate ``values`` against ``model``.

    Args:
        model: the plugin's parameter model.
        values: raw values (from Hydra or a dict); ``None`` means all defaults.
        prefix: dotted config path used in error messages (``"controller"``).
        plugin: human name of the plugin (``"controller flacco"``).

    Raises:
        ParameterError: naming each failing field, its value and what is allowed.
    """
    try:
        return model.model_validate(dict(values or {}))
    except pydantic.ValidationError as exc:
        raise ParameterError(plugin, problems_of(model, exc, prefix)) from None


def problems_of(model: type[BaseModel], exc: pydantic.ValidationError,
                prefix: str = "") -> list[tuple[str, Any, str]]:
    """``(dotted field, value, what is allowed)`` for each error of a pydantic validation
    of ``model`` (``prefix`` is prepended to the field path, e.g. ``"controller"``).  A
    cross-field (model) validator's error names the fields it is about, not the dict."""
    problems, short = [], set()
    for err in exc.errors():
        loc = tuple(err.get("loc", ()))
        if not loc and isinstance(err.get("input"), Mapping):
            problems += _cross_field(model, dict(err["input"]), prefix, err)
            continue
        given = err.get("input")
        if err.get("type") == "missing" and len(loc) > 1 and isinstance(loc[-1], int) \
                and isinstance(given, (list, tuple)):  # too few values: one problem, the field's
            loc = loc[:-1]
            if loc in short:
                continue
            short.add(loc)
            err = {**err, "type": "too_short", "msg": f"too few values ({len(given)})"}
        path = ".".join([*([prefix] if prefix else []), *map(str, loc)]) or "(top level)"
        problems.append((path, given, _allowed(model, loc, err)))
    return problems


def _cross_field(model: type[BaseModel], values: dict[str, Any], prefix: str,
                 err: Mapping[str, Any]) -> list[tuple[str, Any, str]]:
    """One problem per field a model validator's message names (its value as given, else
    its default), or per field the user set when the message names none."""
    msg = err.get("msg", "invalid combination").removeprefix("Value error, ")
    named = [f for f in model.model_fields if re.search(rf"\b{re.escape(f)}\b", msg)]
    fields = named or list(values) or list(model.model_fields)
    return [(".".join([*([prefix] if prefix else []), f]),
             values.get(f, field_default(model.model_fields[f])), JointRule(msg))
            for f in fields]


def check_constructor(plugin: object, params: PluginParams, dt: float | None = None) -> None:
    """Constructor checks shared by every plugin interface.

    Raises:
        TypeError: ``params`` is not an instance of the plugin's ``Params`` model.
        ValueError: ``dt`` [s] is given and not positive.
    """
    model = type(plugin).Params
    if not isinstance(params, model):
        raise TypeError(f"{type(plugin).__name__} needs {model.__name__}, "
                        f"got {type(params).__name__}")
    if dt is not None and not dt > 0:
        raise ValueError(f"dt must be > 0 [s], got {dt}")
