"""Parameter validation errors name the field, the value and what is allowed."""

from __future__ import annotations

import math

import pytest
from pydantic import Field

from oacfw.errors import ParameterError
from oacfw.params import PluginParams, validate_params


class P(PluginParams):
    rho: float = Field(0.4, gt=0.0, le=2.0, description="influence distance [m]")
    mode: bool = True


def test_defaults_and_string_numbers_from_the_command_line():
    assert validate_params(P, None, "controller", "controller x").rho == 0.4
    assert validate_params(P, {"rho": "0.3"}, "controller", "controller x").rho == 0.3


@pytest.mark.parametrize("values, expected", [
    ({"rho": -1}, ["controller.rho=-1", "> 0.0", "influence distance [m]"]),
    ({"rho": "abc"}, ["controller.rho='abc'", "valid number"]),
    ({"rh": 0.3}, ["controller.rh=0.3", "did you mean 'rho'?", "known parameters: mode, rho"]),
])
def test_errors_name_field_value_and_allowed(values, expected):
    with pytest.raises(ParameterError) as exc:
        validate_params(P, values, "controller", "controller x")
    msg = str(exc.value)
    for part in expected:
        assert part in msg
    assert exc.value.problems[0][0] == expected[0].split("=")[0]


def test_several_unknown_names_are_reported_as_unknown_not_as_invalid_together():
    with pytest.raises(ParameterError) as exc:
        validate_params(P, {"foo": 1, "bar": 2}, "controller", "controller x")
    msg = str(exc.value)
    assert "controller.foo=1, controller.bar=2 are invalid: unknown parameters; known " \
        "parameters: mode, rho" in msg
    assert "together" not in msg


def test_fields_failing_the_same_check_each_are_not_called_invalid_together():
    from oacfw.runner import validate_spec

    with pytest.raises(ParameterError) as exc:
        validate_spec({"controller": 5, "scenario": 6})
    msg = str(exc.value)
    assert "controller=5, scenario=6 are invalid, each: Input should be" in msg
    assert "together" not in msg


def test_a_bare_plugin_name_stands_for_the_plugin_with_its_defaults():
    """As Gymnasium's ``make("name")``: ``run({"controller": "flacco", ...})``."""
    from oacfw.registry import default_registry
    from oacfw.runner import Resolved, validate_spec

    bare = validate_spec({"controller": "flacco", "scenario": "drdo", "plant": "kinematic"})
    full = validate_spec({"controller": {"name": "flacco", "params": {}},
                          "scenario": {"name": "drdo"}})
    assert bare == full
    registry = default_registry()
    assert Resolved(bare, registry).config_hash() == Resolved(full, registry).config_hash()


def test_a_metric_named_twice_is_one_metric_with_one_config_hash():
    from oacfw.registry import default_registry
    from oacfw.runner import Resolved, validate_spec

    base = {"controller": "baseline", "scenario": "srdo"}
    twice = validate_spec({**base, "metrics": ["jerk", "safety", "jerk"]})
    once = validate_spec({**base, "metrics": ["jerk", "safety"]})
    assert twice.metrics == ["jerk", "safety"]
    registry = default_registry()
    assert Resolved(twice, registry).config_hash() == Resolved(once, registry).config_hash()


def test_an_unknown_name_inside_a_plugin_choice_lists_that_choices_fields():
    """A run configuration given in Python with the controller's parameters beside its name
    (not under ``params``): the known names are the choice's, not the run's."""
    from oacfw.runner import validate_spec

    with pytest.raises(ParameterError) as exc:
        validate_spec({"controller": {"name": "remote", "command": "x"},
                       "scenario": {"name": "drdo"}})
    msg = str(exc.value)
    assert "controller.command='x' is invalid: unknown parameter; known parameters: name, " \
        "params" in msg
    assert "seed" not in msg


class Geometry(PluginParams):
    centre: tuple[float, float, float] = (0.5, 0.0, 0.25)
    angle: float = 0.0
    radius: float = Field(0.1, gt=0.0, le=1.0)
    cutoff: float = Field(math.inf, gt=0.0)
    unset: float = math.nan  # a third party's own default is left alone
    extra: dict = Field(default_factory=dict)


@pytest.mark.parametrize("values, field, expected", [
    ({"angle": math.nan}, "angle", "NaN is not a number a parameter can take; expected float"),
    ({"centre": [0.5, math.nan, 0.2]}, "centre",
     "NaN is not a number a parameter can take; expected tuple[float, float, float]"),
    ({"centre": (math.inf, 0.0, 0.2)}, "centre",
     "an infinite value is allowed only where the default is one"),
    ({"angle": -math.inf}, "angle", "an infinite value is allowed only where the default is one"),
    ({"radius": math.nan}, "radius", "NaN is not a number a parameter can take; expected "
     "float > 0.0 and <= 1.0"),  # not the bound's 'should be less than or equal to 1'
    ({"cutoff": math.nan}, "cutoff", "NaN is not a number a parameter can take"),
])
def test_a_number_given_must_be_finite_naming_the_field(values, field, expected):
    with pytest.raises(ParameterError) as exc:
        validate_params(Geometry, values, "scenario", "scenario x")
    assert exc.value.problems[0][0] == f"scenario.{field}"
    assert expected in str(exc.value) and "Value error" not in str(exc.value)


def test_too_few_values_for_a_tuple_are_one_problem_of_the_field():
    with pytest.raises(ParameterError) as exc:
        validate_params(Geometry, {"centre": [0.5]}, "scenario", "scenario x")
    assert exc.value.problems == [("scenario.centre", [0.5], "too few values (1); expected "
                                   "tuple[float, float, float]")]


def test_inf_is_taken_where_the_default_is_inf_and_defaults_and_dicts_are_left_alone():
    p = validate_params(Geometry, {"cutoff": math.inf, "extra": {"gain": math.nan}},
                        "scenario", "scenario x")
    assert p.cutoff == math.inf and math.isnan(p.unset) and math.isnan(p.extra["gain"])
    assert math.isnan(validate_params(Geometry, {"unset": math.nan}, "s", "s x").unset)


def test_params_are_frozen():
    p = validate_params(P, None, "controller", "controller x")
    with pytest.raises(Exception):
        p.rho = 1.0


def test_plugin_constructors_validate_their_arguments(registry, robot):
    cls = registry.get("controller", "baseline").cls
    with pytest.raises(TypeError, match="needs BaselineParams"):
        cls(P(), robot, 1e-3)
    with pytest.raises(ValueError, match="dt must be > 0"):
        cls(cls.Params(), robot, 0.0)
    scen = registry.get("scenario", "srdo").cls
    with pytest.raises(TypeError, match="needs SRDOParams"):
        scen(P())
