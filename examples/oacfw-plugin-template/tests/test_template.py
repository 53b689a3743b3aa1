"""The template's plugins conform to oacfw's contracts, and run end to end."""

import math

from oacfw.runner import run
from oacfw.testing import check_controller, check_metric, check_scenario
from oacfw_template.controller import TemplateDamper
from oacfw_template.metric import NearTime
from oacfw_template.scenario import TemplateCrossing


def test_the_controller_conforms():
    check_controller(TemplateDamper)  # raises ConformanceError saying what to fix


def test_the_scenario_conforms():
    check_scenario(TemplateCrossing)


def test_the_metric_conforms():
    check_metric(NearTime)


def test_the_damper_keeps_more_clearance_than_the_baseline():
    def clearance(controller):
        r = run({"controller": {"name": controller}, "scenario": {"name": "template_crossing"},
                 "metrics": ["safety", "template_near_time"], "save_trace": False})
        assert r.status == "completed", r.error
        assert not math.isnan(r.metrics["near_time"])
        return r.metrics["min_clearance"]

    assert clearance("template_damper") > clearance("baseline") + 0.01
