"""Parameter validation errors name the field, the value and what is allowed."""

from __future__ import annotations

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
