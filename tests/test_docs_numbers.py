"""Numbers typed in the prose of README.md and docs/ are checked, never just typed.

Every quantity in the prose (a number with a decimal point or a unit) outside the generated
blocks (``<!-- oacfw:NAME -->``, ``<!-- fidelity-controllers:NAME -->``), code spans and
fences must be in :data:`CHECKED`, where each entry says what verifies it, and that check
is run here:

* ``("param", "<plugin>.<field>", ...)``: the value equals the default of that plugin
  parameter (or is one of its elements, for ranges), converted to SI;
* ``("const", "<module>:<name>")``: a constant of the code;
* ``("config", "<key>")`` / ``("period", "<key>")``: a top-level default of
  ``conf/config.yaml`` (or its reciprocal, a period);
* ``("test", "<file>::<test>")``: that test exists and asserts the number (its source
  contains it as written);
* ``("python", "requires-python")``: the Python version pyproject.toml requires;
* ``("version", "<distribution>")``: the installed distribution's version starts with it.

A ``param`` whose field ends in ``_us`` or ``_ms`` holds micro- or milliseconds; a
``test`` check may give the snippet of the test's source that states the number (a
command-line argument, say) instead of the number in SI.

A new typed number fails until it is generated or listed with its check.  Two docs are
not covered yet: docs/fidelity.md and docs/sweeps.md hold measurement records of earlier
runs (speed tables) that no run reproduces.
"""

from __future__ import annotations

import ast
import importlib
import importlib.metadata
import re
from pathlib import Path

import pytest

from oacfw.registry import default_registry

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"<!-- (oacfw|fidelity-controllers):(?P<n>[a-z0-9-]+) -->.*?"
                   r"<!-- /(oacfw|fidelity-controllers):(?P=n) -->", re.S)
STRIP = [BLOCK, re.compile(r"```.*?```", re.S), re.compile(r"`[^`\n]*`"),
         re.compile(r"\]\([^)]*\)|https?://\S+")]
#: a number (not part of a dotted address or version like 127.0.0.2) and its unit
QUANTITY = re.compile(
    r"(?<![\w.\-−])(?P<num>[-−]?\d+(?:\.\d+)?)(?!\.\d)"
    r"(?:\s?(?P<unit>%|µs|ms|mm|cm|kHz|Hz|m/s|rad|m|s)(?![\w/]))?")
UNIT = {"": 1.0, "%": 0.01, "µs": 1e-6, "ms": 1e-3, "mm": 1e-3, "cm": 1e-2, "kHz": 1e3,
        "Hz": 1.0, "m/s": 1.0, "rad": 1.0, "m": 1.0, "s": 1.0}

FAMILIES = ("param", "approach.*", "crossing.*", "pick_place.*")
CHECKED: dict[str, dict[str, tuple]] = {
    "README.md": {
        "3.11": ("python", "requires-python"),
        "10 s": ("param", "drdo.duration", "srdo.duration"),
        "1 kHz": ("config", "control_rate_hz"),
        "1 ms": ("period", "control_rate_hz"),
        "0.1 m": ("param", "score.e_tol"),
        "1 cm": ("param", "manipulability.jump_distance", "ding.switch_hysteresis",
                 "escobedo.switch_hysteresis", "pybullet.min_obstacle_radius"),
        "20 ms": ("param", "manipulability.jump_hold", "safety.jump_hold"),
        "9.079 s": ("test", "tests/test_self_collision.py::"
                    "test_ding_drdo_pybullet_ends_in_a_self_collision_by_the_one_definition"),
        "2 mm": ("const", "oacfw.distance:SELF_CONTACT_TOLERANCE"),
        "51 ms": ("param", "jerk.sg_window_s"),
        "95 %": ("const", "oacfw.reporting.stats:LEVEL"),
        "1 s": ("param", "drdo.ramp_time", "drdo.obstacle_delay"),
        "0.3 m/s": ("param", "drdo.speed"),
    },
    "docs/franka.md": {
        "0.21": ("version", "pylibfranka"),
        "1 kHz": ("config", "control_rate_hz"),
        "1 ms": ("period", "control_rate_hz"),
        "0.2": ("param", "franka.move_speed_scale"),
        "4 ms": ("param", "franka.step_budget_us"),
        "2.175": ("const", "oacfw_plugins.plants._franka_filter:PANDA_V_MAX"),
        "2.61": ("const", "oacfw_plugins.plants._franka_filter:PANDA_V_MAX"),
        "7.5": ("const", "oacfw_plugins.plants._franka_filter:PANDA_A_MAX"),
        "12.5": ("const", "oacfw_plugins.plants._franka_filter:PANDA_A_MAX"),
        "0.01 rad": ("param", "franka.position_margin"),
        "100 Hz": ("test", "tests/test_franka_filter.py::adversarial",  # the tests' streams
                   "a 100 Hz controller held for 10 cycles"),
        "3 ms": ("test", "tests/test_plant_franka.py::"
                 "test_brief_jitter_and_reordering_are_ridden_through_and_counted",
                 '"--jitter-ms", "3"'),
        "0.03": ("const", "oacfw_plugins.plants._franka_loop:_MOVE_FLOOR"),
        "5.0 s": ("const", "oacfw_plugins.plants.franka:_LOOP_STALL_S"),
    },
    "docs/remote.md": {
        "2 s": ("const", "oacfw.remote.link:STOP_GRACE_S"),
        "20 ms": ("const", "oacfw.remote.shm:IDLE_S"),
    },
    "docs/plugins.md": {
        "95 %": ("const", "oacfw.reporting.stats:LEVEL"),
        "1 kHz": ("config", "control_rate_hz"),
        "1 s": ("const", "oacfw.testing.scenes:EPISODE_S"),
        "0.2 s": ("const", "oacfw.testing.controllers:COMPARE_S"),
    },
    "docs/reliability.md": {
        "0.1 s": ("const", "oacfw.sweep.launch:WATCH_INTERVAL_S"),
        "3600 s": ("test", "tests/test_reliability.py::"
                   "test_a_huge_trace_is_announced_with_its_memory_before_it_is_reserved",
                   "3600 s at 10 kHz"),
        "10 kHz": ("test", "tests/test_reliability.py::"
                   "test_a_huge_trace_is_announced_with_its_memory_before_it_is_reserved",
                   "bytes_needed(36_000_000"),
        "1.3 m": ("test", "tests/test_reliability_inputs.py::"
                  "test_a_reference_out_of_reach_is_warned_and_one_within_reach_is_not"),
    },
    "docs/reproducibility.md": {
        "1 kHz": ("config", "control_rate_hz"),
        "1 ms": ("period", "control_rate_hz"),
    },
    "docs/controllers.md": {
        "1 kHz": ("config", "control_rate_hz"),
        "1 ms": ("period", "control_rate_hz"),
        "0.9": ("param", "oacfw_ref.limit_fraction"),
        "0.2 m": ("param", "oacfw_ref.d_avoid"),
        "10 s": ("param", "drdo.duration", "srdo.duration"),
    },
    "docs/speed.md": {
        "1.3": ("version", "hydra-core"),
        "10 s": ("param", "drdo.duration"),
        "5 s": ("param", "approach.duration", "crossing.duration", "pick_place.duration"),
        "1 ms": ("period", "control_rate_hz"),
    },
    "docs/suite.md": {
        **{v: FAMILIES for v in (
            "0.3", "−0.35", "0.2", "0.65", "0.35", "0.6", "0.1", "0.2 m", "0.3 m/s", "0.4 m",
            "0.15 m", "0.08", "0.5 s", "5 s", "0.05 m", "0.35 m/s", "0.6 m", "80 %", "30 Hz",
            "0.01 m", "50 Hz", "1 cm", "0.05 rad", "0.12 m", "0.05")},
        "1 s": ("param", "drdo.ramp_time"),
        "1 kHz": ("config", "control_rate_hz"),
        "10 cm": ("param", "score.e_tol"),
        "95 %": ("const", "oacfw.reporting.stats:LEVEL"),
        "0.95": ("const", "oacfw.reporting.stats:LEVEL"),
        "5 %": ("test", "tests/test_stats.py::test_a_planted_difference_is_detected_and_a_null_one_is_not"),
        "100 m": ("const", "oacfw_plugins.scenarios._family:PARKED"),
    },
}


def quantities(text: str) -> list[tuple[str, float]]:
    """(as written, SI value) of every quantity in ``text``'s prose."""
    for rx in STRIP:
        text = rx.sub(" ", text)
    out = []
    for m in QUANTITY.finditer(text):
        num, unit = m.group("num"), m.group("unit") or ""
        if "." not in num and not unit:
            continue  # a count or an ordinal, not a measured quantity
        token = f"{num} {unit}".strip()
        out.append((token, float(num.replace("−", "-")) * UNIT[unit]))
    return out


def _defaults(plugin: str) -> dict:
    reg = default_registry()
    for kind in ("scenario", "metric", "controller", "plant"):
        if plugin in reg.names(kind):
            return reg.get(kind, plugin).cls.Params().model_dump()
    raise KeyError(plugin)


def _flat(v):
    if isinstance(v, (list, tuple)):
        for x in v:
            yield from _flat(x)
    elif isinstance(v, (int, float)) and not isinstance(v, bool):
        yield float(v)


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def verify(token: str, value: float, check: tuple) -> str | None:
    """None if ``check`` verifies ``value``; else why not."""
    kind, *args = check
    if kind == "param":
        for spec in args:
            plugin, field = spec.split(".")
            d = _defaults(plugin)
            si = 1e-6 if field.endswith("_us") else 1e-3 if field.endswith("_ms") else 1.0
            vals = [si * x for k, v in d.items() if field in ("*", k) for x in _flat(v)]
            if field != "*" and not any(_close(value, x) for x in vals):
                return f"{spec} = {d.get(field)!r}, not {value:g}"
        if args[0].endswith(".*") and not any(
                _close(value, x) for spec in args for x in _flat(list(
                    _defaults(spec.split(".")[0]).values()))):
            return f"no default of {', '.join(args)} is {value:g}"
        return None
    if kind == "const":
        mod, name = args[0].split(":")
        got = getattr(importlib.import_module(mod), name)
        ok = any(_close(value, abs(x)) for x in _flat(got if isinstance(got, (list, tuple))
                                                       else [got]))
        return None if ok else f"{args[0]} = {got!r}"
    if kind in ("config", "period"):
        cfg = (ROOT / "conf" / "config.yaml").read_text()
        got = float(re.search(rf"^{args[0]}:\s*([\d.]+)", cfg, re.M).group(1))
        got = 1.0 / got if kind == "period" else got
        return None if _close(value, got) else f"conf/config.yaml {args[0]} gives {got:g}"
    if kind == "test":
        path, name = args[0].split("::")
        tree = ast.parse((ROOT / path).read_text())
        fn = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == name]
        if not fn:
            return f"no test {args[0]}"
        lines = (ROOT / path).read_text().splitlines()
        first = min([fn[0].lineno, *(d.lineno for d in fn[0].decorator_list)])
        src = "\n".join(lines[first - 1:fn[0].end_lineno])  # with its parametrize
        num = f"{value:g}"  # as the test writes it, in SI
        if len(args) > 1:  # or as the snippet given writes it (a CLI argument, say)
            return None if args[1] in src else f"{args[0]} has no {args[1]!r}"
        return None if num in src else f"{args[0]} does not assert {num}"
    if kind == "version":
        got = importlib.metadata.version(args[0])
        return None if (got + ".").startswith(token + ".") else f"{args[0]} is {got}"
    if kind == "python":
        req = re.search(r'requires-python\s*=\s*">=\s*([\d.]+)"',
                        (ROOT / "pyproject.toml").read_text()).group(1)
        return None if req == token else f"pyproject requires >= {req}"
    return f"unknown check {kind!r}"


@pytest.mark.parametrize("doc", sorted(CHECKED))
def test_every_number_in_the_prose_is_generated_or_checked(doc):
    text = (ROOT / doc).read_text()
    listed = CHECKED[doc]
    unchecked = sorted({t for t, _ in quantities(text) if t not in listed})
    assert not unchecked, (f"{doc}: numbers in the prose that no test checks: {unchecked}; "
                           "generate them in a block or add them to CHECKED with a check")
    bad = {t: why for t, v in quantities(text)
           if (why := verify(t, v, listed[t])) is not None}
    assert not bad, f"{doc}: {bad}"


def test_the_checked_list_has_no_stale_entries():
    for doc, listed in CHECKED.items():
        seen = {t for t, _ in quantities((ROOT / doc).read_text())}
        assert not set(listed) - seen, (doc, sorted(set(listed) - seen))


def test_a_typed_number_is_caught_and_a_wrong_check_fails():
    assert quantities("waits 1.5 s, at 127.0.0.2, `2.5 m` in code, 6 seeds") == [("1.5 s", 1.5)]
    assert verify("51 ms", 0.051, ("param", "jerk.sg_window_s")) is None
    assert verify("52 ms", 0.052, ("param", "jerk.sg_window_s")) is not None
    # a field in microseconds, in SI; a version; a test's own snippet
    assert verify("4 ms", 0.004, ("param", "franka.step_budget_us")) is None
    assert verify("5 ms", 0.005, ("param", "franka.step_budget_us")) is not None
    assert verify("0.21", 0.21, ("version", "pylibfranka")) is None
    assert verify("0.2", 0.2, ("version", "pylibfranka")) is not None
    jitter = ("test", "tests/test_plant_franka.py::"
              "test_brief_jitter_and_reordering_are_ridden_through_and_counted")
    assert verify("3 ms", 0.003, (*jitter, '"--jitter-ms", "3"')) is None
    assert verify("4 ms", 0.004, (*jitter, '"--jitter-ms", "4"')) is not None
    assert verify("3 mm", 0.003, ("const", "oacfw.distance:SELF_CONTACT_TOLERANCE"))
