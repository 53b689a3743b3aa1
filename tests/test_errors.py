"""oacfw's errors keep their message, type and attributes through pickling (worker
processes, joblib, Ray, ``multiprocessing``)."""

from __future__ import annotations

import pickle

import pytest

from oacfw.errors import (ConformanceError, DuplicatePluginError, JointRule, NonFiniteError,
                          ParameterError, RunDirectoryError, RunDirectoryInUseError,
                          UnknownPluginError, ValueNameClashError)
from oacfw.remote.errors import ProtocolError, RemoteControllerError

def _report():
    from oacfw.testing.report import Report

    report = Report("controller", "x")
    report.fail("shape", "qd of shape (6,)")
    return report


ERRORS = [
    ParameterError("controller flacco", [("controller.rho", -1, "> 0"),
                                         ("controller.d_0l", 0.3, JointRule("d_0l < d_0u")),
                                         ("controller.d_0u", 0.2, JointRule("d_0l < d_0u"))]),
    UnknownPluginError("controller", "flaco", ["flacco", "ding"]),
    DuplicatePluginError("controller", "x", "a.X", "b.X"),
    ValueNameClashError("min_clearance", "a", "b", ("safety", "mine")),
    RunDirectoryInUseError("/tmp/run", "abc", "in use"),
    RunDirectoryError("/tmp/run", "cannot write"),
    NonFiniteError("controller flacco qd", 12, "NaN in joint 3"),
    RemoteControllerError("'cpp' 1.0", 7, "hung up"),
    ProtocolError("'cpp' 1.0", None, "version 9"),
    ConformanceError(_report()),
]


@pytest.mark.parametrize("err", ERRORS, ids=lambda e: type(e).__name__)
def test_an_error_survives_pickling_with_its_message_and_attributes(err):
    """Before: ``pickle.loads`` called the constructor with the message alone and raised
    ``TypeError: __init__() missing ... argument`` in place of the error."""
    again = pickle.loads(pickle.dumps(err))
    assert type(again) is type(err) and str(again) == str(err) and again.args == err.args
    assert vars(again).keys() == vars(err).keys()
    assert all(repr(vars(again)[k]) == repr(v) for k, v in vars(err).items())


def test_a_parameter_errors_problems_keep_which_fields_fail_together():
    again = pickle.loads(pickle.dumps(ERRORS[0]))
    assert isinstance(again.problems[1][2], JointRule) and again.problems == ERRORS[0].problems
