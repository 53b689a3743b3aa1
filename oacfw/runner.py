"""Run one episode: resolve plugins, loop controller <-> plant, record, score, write."""

from __future__ import annotations

import datetime as _dt
import time
import traceback
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

import oacfw
from oacfw.distance import DistanceQuery
from oacfw.errors import ConfigError
from oacfw.params import validate_params
from oacfw.registry import PluginSpec, Registry, default_registry
from oacfw.results import ErrorInfo, MetricInfo, PluginInfo, RunResult, TimingStats
from oacfw.robot import RobotModel
from oacfw.scenario import scenario_id
from oacfw.trace import RunData, Trace, TraceRecorder
from oacfw.types import FALLBACK_STATUSES, NO_EVENTS, Obstacles



class PluginChoice(BaseModel):
    """A plugin name and its raw (not yet validated) parameters."""

    model_config = ConfigDict(extra="forbid")
    name: str
    params: dict[str, Any] = Field(default_factory=dict)


class RunSpec(BaseModel):
    """What to run.  Built from the Hydra config by the CLI, or directly in Python."""

    model_config = ConfigDict(extra="forbid")
    controller: PluginChoice
    scenario: PluginChoice
    plant: PluginChoice = PluginChoice(name="kinematic")
    seed: int = Field(0, ge=0)
    control_rate_hz: float = Field(1000.0, gt=0.0, le=10000.0, description="[Hz]")
    metrics: list[str] | None = Field(None, description="metric names; None = all installed")
    save_trace: bool = True


class Resolved:
    """A RunSpec with every plugin looked up and every parameter validated."""

    def __init__(self, spec: RunSpec, registry: Registry):
        self.spec = spec
        self.plugins: dict[str, tuple[PluginSpec, Any]] = {}
        for kind in ("controller", "scenario", "plant"):
            choice: PluginChoice = getattr(spec, kind)
            ps = registry.get(kind, choice.name)
            params = validate_params(ps.cls.Params, choice.params, kind, f"{kind} {choice.name}")
            self.plugins[kind] = (ps, params)
        names = spec.metrics if spec.metrics is not None else registry.names("metric")
        self.metrics = [registry.get("metric", m) for m in names]

    def info(self, kind: str) -> PluginInfo:
        ps, params = self.plugins[kind]
        return PluginInfo(kind=kind, name=ps.name, distribution=ps.distribution,
                          version=ps.version, params=params.model_dump(mode="json"))


def _perceive(obs: Obstacles, buf: Obstacles) -> Obstacles:
    """The controller's view: invisible obstacles have NaN position and velocity.

    When every obstacle is visible the scenario's own object is passed as is.
    """
    visible = obs.visible.tolist()  # 1 kHz: a list test is cheaper than numpy's .all()
    if False not in visible:
        return obs
    np.copyto(buf.position, obs.position)
    np.copyto(buf.velocity, obs.velocity)
    np.copyto(buf.radius, obs.radius)
    np.copyto(buf.visible, obs.visible)
    hidden = ~obs.visible
    buf.position[hidden] = np.nan
    buf.velocity[hidden] = np.nan
    return buf


def score(run: RunData, metric_specs: list[PluginSpec]) -> tuple[dict, dict, dict]:
    """Compute every metric on a run; a failing metric is reported, never raised.

    Returns:
        (values, infos, errors): scalar name -> value, scalar name -> MetricInfo, metric
        name -> error message.
    """
    values: dict[str, float | None] = {}
    infos: dict[str, MetricInfo] = {}
    errors: dict[str, str] = {}
    for ms in metric_specs:
        metric = ms.cls()
        for s in metric.scalars:
            infos[s.name] = MetricInfo(metric=ms.name, unit=s.unit, direction=s.direction,
                                       aggregation=s.aggregation, description=s.description)
            values[s.name] = None
        try:
            out = metric.compute(run)
        except Exception as exc:  # one broken metric must not lose the others
            errors[ms.name] = f"{type(exc).__name__}: {exc}"
            continue
        for key, v in out.scalars.items():
            v = float(v)
            values[key] = v if np.isfinite(v) else None
    return values, infos, errors


def _timing(us: np.ndarray, dt: float) -> TimingStats | None:
    if us.size == 0:
        return None
    p50, p99 = np.percentile(us, [50, 99])
    return TimingStats(p50_us=float(p50), p99_us=float(p99), max_us=float(us.max()),
                       mean_us=float(us.mean()), budget_us=dt * 1e6,
                       over_budget_steps=int(np.count_nonzero(us > dt * 1e6)))


def run(spec: RunSpec | Mapping[str, Any], out_dir: str | Path | None = None,
        registry: Registry | None = None) -> RunResult:
    """Run one episode and return its result; write it to ``out_dir`` if given.

    Configuration errors raise :class:`~oacfw.errors.ConfigError` before anything runs.
    Any later failure (a controller or plant exception) ends the episode: the trace so far,
    its metrics and a ``failed`` result with the error are still written.
    """
    spec = spec if isinstance(spec, RunSpec) else RunSpec.model_validate(spec)
    registry = registry or default_registry()
    res = Resolved(spec, registry)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    dt = 1.0 / spec.control_rate_hz
    (c_spec, c_par), (s_spec, s_par), (p_spec, p_par) = (
        res.plugins["controller"], res.plugins["scenario"], res.plugins["plant"])
    base = dict(
        oacfw_version=oacfw.__version__,
        created_at=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        controller=res.info("controller"), scenario=res.info("scenario"),
        scenario_id=scenario_id(s_spec.cls),
        plant=res.info("plant"), seed=spec.seed, control_rate_hz=spec.control_rate_hz,
    )
    wall0 = time.perf_counter()
    status, termination, error = "completed", None, None
    recorder, plant, scenario = None, None, None
    phase, k = "setup", None
    try:
        scenario = s_spec.cls(s_par)
        scenario.reset(np.random.default_rng(spec.seed))
        observer = RobotModel()
        q0 = np.asarray(scenario.initial_configuration(observer), float)
        controller = c_spec.cls(c_par, RobotModel(), dt)
        plant = p_spec.cls(p_par, RobotModel(), dt)
        obs = scenario.obstacles(0.0)
        n_obs, obs_radius = obs.count, obs.radius.copy()
        seen = Obstacles(obs.position.copy(), obs.velocity.copy(), obs.radius.copy(),
                         obs.visible.copy())
        state = plant.reset(q0, obs)
        sense = scenario.perceive
        controller.reset(state, _perceive(sense(0.0, obs), seen))
        n_steps = int(round(scenario.duration / dt))
        query = DistanceQuery(observer, n_obs, include_base=True)
        recorder = TraceRecorder(n_steps, n_obs, controller.max_control_points)
        clock = time.perf_counter_ns
        record = recorder.record
        phase = "episode"
        for k in range(n_steps):
            t = state.t
            obs = scenario.obstacles(t)
            ref = scenario.reference(t)
            view = _perceive(sense(t, obs), seen)
            t0 = clock()
            cmd = controller.step(state, view, ref)
            us = (clock() - t0) * 1e-3
            record(state, obs, ref, cmd, us)
            state = plant.step(cmd.qd, obs)
            events = plant.events
            if events is not NO_EVENTS:
                recorder.record_events(events)
                if events.terminated:
                    status, termination = "terminated", events.terminated
                    break
        k = None
    except ConfigError:
        raise
    except Exception as exc:
        status = "failed"
        error = ErrorInfo(type=type(exc).__name__, message=str(exc), phase=phase, step=k,
                          traceback=traceback.format_exc(limit=8))
    finally:
        if plant is not None:
            plant.close()

    if recorder is not None and recorder.n:
        try:
            recorder.add_ground_truth(observer, query, obs_radius.tolist())
        except Exception as exc:  # keep the recorded rows; the EE/clearance columns are lost
            if error is None:
                status = "failed"
                error = ErrorInfo(type=type(exc).__name__, message=str(exc),
                                  phase="ground_truth", traceback=traceback.format_exc(limit=8))
    result_kw: dict[str, Any] = dict(status=status, termination=termination, error=error)
    if recorder is not None and recorder.n:
        meta = {"dt": dt, "controller": c_spec.name, "scenario": s_spec.name,
                "plant": p_spec.name, "seed": spec.seed}
        if out is not None and spec.save_trace:
            trace = recorder.save(out / "trace.npz", obs_radius, meta)
        else:
            trace = Trace(recorder.arrays(obs_radius, meta))
        st = trace.status
        result_kw.update(
            n_steps=len(trace), end_time_s=float(trace.t[-1] + dt),
            compute_time=_timing(trace.compute_us, dt),
            qp_fallbacks=int(np.isin(st, [int(s) for s in FALLBACK_STATUSES]).sum()),
            trace_file="trace.npz" if out is not None and spec.save_trace else None,
        )
        values, infos, errors = score(RunData(trace, None, out), res.metrics)
        result_kw.update(metrics=values, metric_info=infos, metric_errors=errors)
    else:
        result_kw["trace_file"] = None
    result = RunResult(**base, wall_time_s=time.perf_counter() - wall0, **result_kw)
    if out is not None:
        result.save(out / "result.json")
    return result


def invalid_result(spec_like: Mapping[str, Any], error: Exception) -> RunResult:
    """A result for a run whose configuration was rejected (nothing ran).

    For a :class:`~oacfw.errors.ParameterError`, ``params`` of each plugin hold only the
    rejected values (``{}`` for a plugin whose parameters were not at fault), so tables
    label the run by what was wrong with it; otherwise they hold the raw values given.
    """
    bad: dict[str, dict[str, Any]] = {}
    for path, value, _ in getattr(error, "problems", []):
        kind, _, field = path.partition(".")
        bad.setdefault(kind, {})[field] = value

    def info(kind: str) -> PluginInfo:
        c = spec_like.get(kind) or {}
        params = bad.get(kind, {}) if bad else dict(c.get("params", {}))
        return PluginInfo(kind=kind, name=str(c.get("name", "?")), params=params)

    s_name = str((spec_like.get("scenario") or {}).get("name", "?"))
    try:
        s_id = scenario_id(default_registry().get("scenario", s_name).cls)
    except ConfigError:  # an unknown scenario: no version to record
        s_id = None
    return RunResult(
        oacfw_version=oacfw.__version__,
        created_at=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        controller=info("controller"), scenario=info("scenario"), plant=info("plant"),
        scenario_id=s_id,
        seed=int(spec_like.get("seed", 0) or 0),
        control_rate_hz=float(spec_like.get("control_rate_hz", 1000.0) or 1000.0),
        status="invalid", trace_file=None,
        error=ErrorInfo(type=type(error).__name__, message=str(error), phase="config"),
    )
