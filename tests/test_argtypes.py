"""The command-line tools' numeric options refuse what they cannot use, naming it."""

from __future__ import annotations

import argparse
import math
import re

import pytest

from oacfw._argtypes import number
from oacfw.reporting.replay import main as view_main


@pytest.mark.parametrize("text, kind, bounds, why", [
    ("0", float, {"gt": 0.0}, "0 is invalid: expected a finite number > 0"),
    ("nan", float, {"gt": 0.0}, "nan is invalid: expected a finite number > 0"),
    ("-inf", float, {}, "-inf is invalid: expected a finite number"),
    ("abc", float, {}, "'abc' is not a finite number"),
    ("0", int, {"ge": 1}, "0 is invalid: expected an integer >= 1"),
    ("2.5", int, {"ge": 1}, "'2.5' is not an integer"),
    ("2e6", float, {"ge": 0.0, "le": 1e6}, "2e6 is invalid: expected a finite number >= 0 and "
     "<= 1e+06"),
])
def test_a_number_out_of_range_or_not_finite_is_refused_naming_it(text, kind, bounds, why):
    with pytest.raises(argparse.ArgumentTypeError, match=f"^{re.escape(why)}$"):
        number(kind, **bounds)(text)


def test_a_number_in_range_is_parsed_as_its_kind():
    assert number(gt=0.0)("0.5") == 0.5 and number(int, ge=16)("16") == 16
    assert math.isclose(number()("-25"), -25.0)


@pytest.mark.parametrize("fps", ["nan", "0", "-1"])
def test_the_replay_refuses_a_frame_rate_it_cannot_use_before_reading_the_run(fps, capsys,
                                                                              tmp_path):
    with pytest.raises(SystemExit) as exc:  # (the directory is not read: no run there)
        view_main([str(tmp_path), "--fps", fps])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"argument --fps: {fps} is invalid: expected a finite number > 0" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("option, value, why", [
    ("--sessions", "0", "0 is invalid: expected an integer >= 1"),  # (it served for ever)
    ("--sessions", "-1", "-1 is invalid: expected an integer >= 1"),
])
def test_serve_refuses_a_session_count_or_spin_it_cannot_use(option, value, why, capsys):
    from oacfw.remote.__main__ import main as remote_main

    with pytest.raises(SystemExit) as exc:
        remote_main(["serve", "--controller", "flacco", "--endpoint",
                     "unix:///tmp/oacfw-never.sock", option, value])
    assert exc.value.code == 2
    assert f"argument {option}: {why}" in capsys.readouterr().err
