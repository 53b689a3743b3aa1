"""Plugin parameter models: every plugin declares one, with defaults, units and bounds."""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping
from typing import Any

import pydantic
from pydantic import BaseModel, ConfigDict
from pydantic.fields import FieldInfo

from oacfw.errors import UNKNOWN, ParameterError


class PluginParams(BaseModel):
    """Base class of every plugin's parameter model.

    Subclasses declare fields with ``pydantic.Field(default, ge=..., description="... [unit]")``.
    Models are frozen (a run's parameters never change while it runs) and reject unknown
    fields, so a typo in ``controller.rhoo=0.3`` is an error rather than a silent default.
    Values are parsed strictly enough that ``"abc"`` for a float fails, but ``"0.3"`` from a
    command line is accepted.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)


def field_bounds(field: FieldInfo) -> str:
    """A field's numeric bounds as text, e.g. ``"> 0.0 and <= 5.0"`` (``""`` if none)."""
    parts = []
    for meta in field.metadata:
        for attr, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
            val = getattr(meta, attr, None)
            if val is not None:
                parts.append(f"{sym} {val}")
    return " and ".join(parts)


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
    field = model.model_fields.get(str(loc[0])) if loc else None
    if err.get("type") == "extra_forbidden":
        known = list(_owner(model, loc).model_fields)
        near = difflib.get_close_matches(str(loc[-1]) if loc else "", known, 1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        return f"{UNKNOWN}; {hint}known parameters: {', '.join(sorted(known))}"
    if field is None:
        return msg
    bounds = field_bounds(field)
    ann = getattr(field.annotation, "__name__", str(field.annotation))
    allowed = f"{msg}; expected {ann}" + (f" {bounds}" if bounds else "")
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
    problems = []
    for err in exc.errors():
        loc = tuple(err.get("loc", ()))
        if not loc and isinstance(err.get("input"), Mapping):
            problems += _cross_field(model, dict(err["input"]), prefix, err)
            continue
        path = ".".join([*([prefix] if prefix else []), *map(str, loc)]) or "(top level)"
        problems.append((path, err.get("input"), _allowed(model, loc, err)))
    return problems


def _cross_field(model: type[BaseModel], values: dict[str, Any], prefix: str,
                 err: Mapping[str, Any]) -> list[tuple[str, Any, str]]:
    """One problem per field a model validator's message names (its value as given, else
    its default), or per field the user set when the message names none."""
    msg = err.get("msg", "invalid combination")
    named = [f for f in model.model_fields if re.search(rf"\b{re.escape(f)}\b", msg)]
    fields = named or list(values) or list(model.model_fields)
    return [(".".join([*([prefix] if prefix else []), f]),
             values.get(f, model.model_fields[f].default), msg) for f in fields]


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
