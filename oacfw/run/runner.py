"""Run one episode: resolve plugins, loop controller <-> plant, record, score, write."""

from __future__ import annotations

import datetime as _dt
import gc
import hashlib
import json
import logging
import math
import numbers
import os
import threading
import time
import traceback
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pydantic
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

import oacfw
from oacfw.model.distance import DistanceQuery, SelfDistance
from oacfw.errors import ConfigError, JointRule, NonFiniteError, ParameterError, RunError
from oacfw.run.guard import InputGuard
from oacfw.metric import MetricOutput
from oacfw.params import problems_of, validate_params
from oacfw.registry import PluginSpec, Registry, check_plugin_defaults, default_registry
from oacfw.run.results import (ErrorInfo, HostInfo, MetricInfo, PhaseTimes, PluginInfo, RunResult,
                           TimingStats)
from oacfw.model.robot import RobotModel
from oacfw.scenario import scenario_id
from oacfw.run.rundir import claim, new_run_id, read_claim, release, unclaim
from oacfw.run.trace import RunData, Trace, TraceRecorder, write_npz
from oacfw.types import FALLBACK_STATUSES, NO_EVENTS, Obstacles

log = logging.getLogger("oacfw")

#: a trace buffer larger than this [bytes] is announced before it is reserved
TRACE_WARN_BYTES = 1 << 30
#: a controller over its control period in more than this fraction of steps is flagged
OVER_BUDGET_WARN_FRACTION = 0.5


class PluginChoice(BaseModel):
    """A plugin name and its raw (not yet validated) parameters; a bare name
    (``"flacco"``) stands for ``{"name": "flacco"}``, the plugin with its defaults."""

    model_config = ConfigDict(extra="forbid")
    name: str
    params: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _bare_name(cls, value: Any) -> Any:
        return {"name": value} if isinstance(value, str) else value


class RunSpec(BaseModel):
    """What to run.  Built from the Hydra config by the CLI, or directly in Python."""

    model_config = ConfigDict(extra="forbid")
    controller: PluginChoice
    scenario: PluginChoice
    plant: PluginChoice = PluginChoice(name="kinematic")
    seed: int = Field(0, ge=0, description="an integer >= 0 that seeds the scenario")
    control_rate_hz: float = Field(1000.0, gt=0.0, le=10000.0,
                                   description="control loop rate [Hz], 0 < rate <= 10000")
    metrics: list[str] | None = Field(None, description="metric names; None = all installed")
    save_trace: bool = Field(True, description="true or false: write trace.npz")
    trace_storage: Literal["compact", "light", "full"] = Field(
        "compact", description="trace.npz layout (oacfw.run.trace_storage): compact = exact "
        "where a metric needs it, light = smaller (float32, no constraint diagnostics), "
        "full = every column as recorded (float64)")

    @field_validator("metrics")
    @classmethod
    def _each_metric_once(cls, names: list[str] | None) -> list[str] | None:
        """A name given twice is the same metric (one score, one config hash)."""
        return None if names is None else list(dict.fromkeys(names))


def validate_spec(spec: RunSpec | Mapping[str, Any]) -> RunSpec:
    """``spec`` as a :class:`RunSpec`.

    Raises:
        ParameterError: naming each bad top-level field (``seed``, ``control_rate_hz``,
            ``save_trace``...), its value and what is allowed.
    """
    if isinstance(spec, RunSpec):
        return spec
    try:
        return RunSpec.model_validate(spec)
    except pydantic.ValidationError as exc:
        raise ParameterError("the run configuration", problems_of(RunSpec, exc)) from None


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
        if spec.metrics is not None:
            self.metrics = [registry.get("metric", m) for m in spec.metrics]
        else:  # every installed metric: one whose defaults fail is its error (score)
            self.metrics = [registry.get("metric", m, check_defaults=False)
                            for m in registry.names("metric")]

    def info(self, kind: str) -> PluginInfo:
        ps, params = self.plugins[kind]
        return PluginInfo(kind=kind, name=ps.name, distribution=ps.distribution,
                          version=ps.version, params=params.model_dump(mode="json"))

    def config_hash(self) -> str:
        """A stable hash of the validated configuration: plugin names, their parameters
        with defaults filled in, seed, rate, metric names and ``save_trace`` (16 hex)."""
        doc = {kind: {"name": ps.name, "params": params.model_dump(mode="json")}
               for kind, (ps, params) in self.plugins.items()}
        doc.update(seed=self.spec.seed, control_rate_hz=self.spec.control_rate_hz,
                   metrics=[m.name for m in self.metrics], save_trace=self.spec.save_trace)
        blob = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def config_hash(spec: RunSpec | Mapping[str, Any], registry: Registry | None = None) -> str:
    """:meth:`Resolved.config_hash` of ``spec`` (raises :class:`ConfigError` if invalid)."""
    return Resolved(validate_spec(spec), registry or default_registry()).config_hash()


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
        for s in ms.cls.scalars:
            infos[s.name] = MetricInfo(metric=ms.name, unit=s.unit, direction=s.direction,
                                       aggregation=s.aggregation, description=s.description)
            values[s.name] = None
        try:
            check_plugin_defaults(ms)
            got = _checked_scalars(ms.cls().compute(run))
        except Exception as exc:  # one broken metric must not lose the others
            errors[ms.name] = f"{type(exc).__name__}: {exc}"
            continue
        for key, v in got.items():
            values[key] = v if np.isfinite(v) else None
    return values, infos, errors


def _checked_scalars(out: Any) -> dict[str, float]:
    """The scalars of a metric's output as floats; raise TypeError naming what is wrong."""
    if not isinstance(out, MetricOutput):
        raise TypeError(f"compute() returned {type(out).__name__}, expected MetricOutput")
    if not isinstance(out.scalars, Mapping):
        raise TypeError(f"MetricOutput.scalars is a {type(out.scalars).__name__}, expected a "
                        f"dict of name -> number")
    got, bad = {}, []
    for key, v in out.scalars.items():
        if isinstance(v, np.ndarray) and v.size == 1:
            v = v.reshape(()).item()
        if isinstance(v, numbers.Real):
            got[str(key)] = float(v)
        else:
            bad.append(f"{key}={v!r}")
    if bad:
        raise TypeError(f"scalar(s) that are not a number (NaN is the way to say undefined): "
                        f"{', '.join(bad)}")
    return got


def _timing(us: np.ndarray, dt: float) -> TimingStats | None:
    if us.size == 0:
        return None
    p50, p99 = np.percentile(us, [50, 99])
    return TimingStats(p50_us=float(p50), p99_us=float(p99), max_us=float(us.max()),
                       mean_us=float(us.mean()), budget_us=dt * 1e6,
                       over_budget_steps=int(np.count_nonzero(us > dt * 1e6)))


def _cycle_timing(ends: np.ndarray, waits: np.ndarray, dt: float) -> TimingStats | None:
    """Per completed step: its wall time less the plant's wait [us] (zeros: not run)."""
    n = int(np.count_nonzero(ends[1:])) + 1
    return _timing((np.diff(ends[:n]) - np.diff(waits[:n])) * 1e-3, dt)


def run(spec: RunSpec | Mapping[str, Any], out_dir: str | Path | None = None,
        registry: Registry | None = None, *, run_id: str | None = None,
        overwrite: bool = False, takeover: bool = False) -> RunResult:
    """Run one episode and return its result; write it to ``out_dir`` if given.

    Configuration errors raise :class:`~oacfw.errors.ConfigError` before anything runs
    (nothing is created).  ``out_dir`` is then claimed for this run
    (:func:`oacfw.run.rundir.claim`: a directory holding another run's results is refused with
    :class:`~oacfw.errors.RunDirectoryInUseError` unless ``overwrite``).  From there on
    nothing is lost: any failure (setup, a controller or plant exception, a non-finite
    input, the ground-truth pass, writing the trace) ends the episode with a ``failed``
    result whose ``error`` says what and in which phase and step; the trace so far and its
    metrics are still written, and a failing metric is that metric's ``metric_errors`` entry.
    Ctrl-C (``KeyboardInterrupt``) during setup or the episode is such a failure too (error
    type ``KeyboardInterrupt``): once the result is written the ``KeyboardInterrupt`` is
    raised again, carrying it as ``.result``, so that a sweep or a script stops.

    Args:
        run_id: this run's id (a new one if ``None``); the CLI passes the one it claimed.
        overwrite: replace another (finished) run's directory.
        takeover: take over the directory of a killed run (resume).
    """
    spec = validate_spec(spec)
    registry = registry or default_registry()
    res = Resolved(spec, registry)
    run_id = run_id or new_run_id()
    out = Path(out_dir) if out_dir is not None else None
    # a caller that claimed the directory for this run (the CLI) writes its invalid result
    held = out is not None and getattr(read_claim(out), "run_id", None) == run_id
    made = out is not None and not out.exists()
    if out is not None:
        claim(out, run_id, overwrite=overwrite, takeover=takeover)
    dt = 1.0 / spec.control_rate_hz
    (c_spec, c_par), (s_spec, s_par), (p_spec, p_par) = (
        res.plugins["controller"], res.plugins["scenario"], res.plugins["plant"])
    base = dict(
        run_id=run_id, config_hash=res.config_hash(),
        oacfw_version=oacfw.__version__, host=HostInfo.current(),
        created_at=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        controller=res.info("controller"), scenario=res.info("scenario"),
        scenario_id=scenario_id(s_spec.cls),
        plant=res.info("plant"), seed=spec.seed, control_rate_hz=spec.control_rate_hz,
    )
    wall0 = time.perf_counter()
    status, termination, error = "completed", None, None
    recorder, plant, scenario, guard, controller = None, None, None, None, None
    notes: list[str] = []
    logged = 0  # notes[:logged] were logged when they arose
    phase, k = "setup", None
    interrupted: KeyboardInterrupt | None = None
    froze = False  # (gc.freeze() for the episode)
    laps = _Laps()
    try:
        scenario = s_spec.cls(s_par)
        rng = np.random.default_rng(spec.seed)
        unseeded = rng.bit_generator.state
        scenario.reset(rng)
        n_steps = int(round(scenario.duration / dt))
        if n_steps < 1:  # a run of no step would "complete" with no metric
            raise _no_step(s_spec, scenario.duration, spec.control_rate_hz)
        observer = RobotModel()
        q0 = np.asarray(scenario.initial_configuration(observer), float)
        controller = c_spec.cls(c_par, RobotModel(), dt)
        plant = p_spec.cls(p_par, RobotModel(), dt)
        plant.run_label = f"{run_id} in {out}" if out is not None else run_id
        guard = InputGuard(c_spec.name, s_spec.name, p_spec.name, scenario.n_obstacles)
        obs = guard.obstacles(scenario.obstacles(0.0), 0)
        n_obs, obs_radius = obs.count, obs.radius.copy()
        seen = Obstacles(obs.position.copy(), obs.velocity.copy(), obs.radius.copy(),
                         obs.visible.copy())
        state = plant.reset(q0, obs)
        guard.state(state, 0)
        sense = scenario.perceive
        controller.reset(state, _perceive(sense(0.0, obs), seen))
        if controller.provenance:
            base["controller"] = base["controller"].model_copy(
                update={"provenance": dict(controller.provenance)})
        query = DistanceQuery(observer, n_obs, include_base=True)
        _check_memory(TraceRecorder.bytes_needed(n_steps, n_obs, controller.max_control_points),
                      n_steps, scenario.duration, spec.control_rate_hz, notes)
        logged = len(notes)
        recorder = TraceRecorder(n_steps, n_obs, controller.max_control_points)
        clock = time.perf_counter_ns
        record = recorder.record
        g_obs, g_ref, g_cmd, g_state = guard.obstacles, guard.reference, guard.command, guard.state
        # per step: its end [ns] and the plant's total wait so far (index 0: the start)
        ends, waits = np.zeros(n_steps + 1, np.int64), np.zeros(n_steps + 1, np.int64)
        ends[0], waits[0] = clock(), plant.wait_ns
        # what exists now lives through the episode: out of the cyclic collector's reach
        # for its length, so that a full collection of a large process (a notebook, a
        # test session: 0.07 s for 150 000 objects here) cannot stall a control step past
        # a robot's watchdog; the episode's own objects are still collected
        froze = gc.get_freeze_count() == 0  # (a caller's own freeze is left as it is)
        if froze:
            gc.freeze()
        phase = "episode"
        laps.lap("setup_s")
        for k in range(n_steps):
            t = state.t
            obs = g_obs(scenario.obstacles(t), k)
            ref = scenario.reference(t)
            g_ref(ref, k)
            view = _perceive(sense(t, obs), seen)
            t0 = clock()
            cmd = controller.step(state, view, ref)
            us = (clock() - t0) * 1e-3
            g_cmd(cmd.qd, k)
            record(state, obs, ref, cmd, us)
            state = plant.step(cmd.qd, obs)
            ends[k + 1], waits[k + 1] = clock(), plant.wait_ns
            g_state(state, k + 1)
            events = plant.events
            if events is not NO_EVENTS:
                recorder.record_events(events)
                if events.terminated:
                    status, termination = "terminated", events.terminated
                    break
        k = None
    except ConfigError:  # refused in setup (e.g. no step): as before anything ran
        if out is not None and not held:
            unclaim(out, run_id, remove_dir=made)
        raise
    except KeyboardInterrupt as exc:  # Ctrl-C: the episode ends here, and keeps what it did
        status, interrupted = "failed", exc
        error = ErrorInfo(type="KeyboardInterrupt", phase=phase, step=k, message=(
            f"interrupted (Ctrl-C, SIGINT) in the {phase}"
            + (f" at step {k}; the trace up to there and its metrics are kept"
               if k is not None else "")
            + "; a sweep's resume=true runs it again"))
    except Exception as exc:
        status = "failed"
        error = _error(exc, phase, exc.step if isinstance(exc, NonFiniteError) else k)
    finally:
        if froze:
            gc.unfreeze()
        laps.lap("episode_s" if phase == "episode" else "setup_s")
        if controller is not None:
            try:
                controller.close()
            except Exception as exc:  # the episode's data is intact; say so, keep it
                notes.append(f"controller {c_spec.name} close() failed: "
                             f"{type(exc).__name__}: {exc}")
        if plant is not None:
            try:
                plant.close()
            except Exception as exc:  # the episode's data is intact; say so, keep it
                notes.append(f"plant {p_spec.name} close() failed: {type(exc).__name__}: {exc}")
    plant_columns: dict[str, np.ndarray] = {}
    if plant is not None:
        if plant.close_error and error is None:  # e.g. a robot's final ramp-down failed
            status = "failed"
            error = ErrorInfo(type="RobotError", message=plant.close_error, phase="episode")
        if recorder is not None:
            try:
                plant_columns = plant.trace_columns(recorder.n)
            except Exception as exc:  # keep the trace without them
                notes.append(f"plant {p_spec.name} trace_columns() failed: "
                             f"{type(exc).__name__}: {exc}; its columns are not in the trace")

    laps.lap("episode_s")  # closing the plant (a robot's ramp-down) is the episode's
    result_kw: dict[str, Any] = dict(status=status, termination=termination, error=error,
                                     trace_file=None)
    if scenario is not None:  # (drawn from in reset or later in the episode: either counts)
        result_kw["seed_used"] = rng.bit_generator.state != unseeded
    if guard is not None and guard.hidden_steps:
        result_kw["hidden_obstacle_steps"] = guard.hidden_steps
        per = ", ".join(f"obstacle {i}: {int(n)}" for i, n in
                        enumerate(guard.hidden_per_obstacle) if n)
        notes.append(f"scenario {s_spec.name} gave non-finite obstacle data at "
                     f"{guard.hidden_steps} step(s), first at step {guard.first_hidden_step} "
                     f"({per}); those obstacles were not visible at those steps")
    if recorder is not None and recorder.n:
        try:
            recorder.add_ground_truth(observer, query, obs_radius.tolist(),
                                      SelfDistance(observer))
        except Exception as exc:  # keep the recorded rows; the EE/clearance columns are lost
            if error is None:
                result_kw["status"] = "failed"
                result_kw["error"] = error = _error(exc, "ground_truth", None)
        laps.lap("ground_truth_s")
        meta = {"dt": dt, "controller": c_spec.name, "scenario": s_spec.name,
                "plant": p_spec.name, "seed": spec.seed}
        trace, writer = None, None
        if out is not None and spec.save_trace:
            try:  # score the trace as stored: re-scoring the file gives the same numbers
                trace, stored = recorder.stored(out / "trace.npz", obs_radius, meta,
                                                plant_columns, spec.trace_storage)
                writer = _TraceWriter(out / "trace.npz", stored)  # while the metrics run
            except Exception as exc:  # the metrics below still come from memory
                if error is None:
                    result_kw["status"] = "failed"
                    result_kw["error"] = error = _error(
                        exc, "write", None, f"writing {out / 'trace.npz'}: ")
        if trace is None:
            trace = Trace(recorder.arrays(obs_radius, meta, plant_columns))
        laps.lap("write_s")
        st = trace.status
        timing = _timing(trace.compute_us, dt)
        result_kw.update(
            n_steps=len(trace), end_time_s=float(trace.t[-1] + dt), compute_time=timing,
            cycle_time=_cycle_timing(ends, waits, dt),
            qp_fallbacks=int(np.isin(st, [int(s) for s in FALLBACK_STATUSES]).sum()),
        )
        if timing is not None and timing.over_budget_steps > OVER_BUDGET_WARN_FRACTION * len(trace):
            notes.append(
                f"controller {c_spec.name} exceeded its {timing.budget_us:.0f} us control period "
                f"in {timing.over_budget_steps} of {len(trace)} steps (p50 {timing.p50_us:.0f} "
                f"us): it could not run in real time at {spec.control_rate_hz:g} Hz")
        far = _unreachable(s_spec.name, trace, dt)
        if far:
            notes.append(far)
        try:
            values, infos, errors = score(RunData(trace, None, out), res.metrics)
            if errors and trace._dropped:  # a layout without some columns (light): the
                # metrics that need them come from the trace in memory, which has them
                # (docs/sweeps.md: they keep their result.json values)
                again = [ms for ms in res.metrics if ms.name in errors]
                full = Trace(recorder.arrays(obs_radius, meta, plant_columns))
                v, _, errors = score(RunData(full, None, out), again)
                values.update(v)
            result_kw.update(metrics=values, metric_info=infos, metric_errors=errors)
            laps.lap("metrics_s")
        finally:  # never leave with the file half written
            if writer is not None:
                try:
                    writer.wait()
                    result_kw["trace_file"] = "trace.npz"
                except Exception as exc:  # the metrics came from the trace in memory
                    if error is None:
                        result_kw["status"] = "failed"
                        result_kw["error"] = error = _error(
                            exc, "write", None, f"writing {out / 'trace.npz'}: ")
                laps.lap("write_s")  # what the file took beyond the metrics
    for note in notes[logged:]:
        log.warning("oacfw: warning: %s", note)
    result = RunResult(**base, wall_time_s=time.perf_counter() - wall0, warnings=notes,
                       phase_times=PhaseTimes(**laps.times), **result_kw)
    if out is not None:
        try:
            result.save(out / "result.json")
        except OSError as exc:
            raise RunError(f"cannot write {out / 'result.json'}: {exc}; the run's result is "
                           f"lost on disk (status {result.status})") from exc
        release(out, run_id)
    if interrupted is not None:  # saved: now stop the caller (a sweep, a script) as asked
        interrupted.result = result
        raise interrupted
    return result


class _TraceWriter(threading.Thread):
    """Writes ``trace.npz`` (:func:`oacfw.run.trace.write_npz`) in a thread, started at once:
    the run's metrics are computed meanwhile (zlib releases the GIL, so on a free core the
    write costs the run nothing).  :meth:`wait` joins and re-raises the write's error."""

    def __init__(self, path: Path, arrays: dict[str, np.ndarray]) -> None:
        super().__init__(name="oacfw-trace-writer")
        self.path, self.arrays = path, arrays
        self.error: BaseException | None = None
        self.start()

    def run(self) -> None:  # noqa: D102 (the thread's body)
        try:
            write_npz(self.path, self.arrays)
        except BaseException as exc:  # handed to the run's thread by wait()
            self.error = exc

    def wait(self) -> None:
        """Wait for the file; raise what writing it raised."""
        self.join()
        if self.error is not None:
            raise self.error


class _Laps:
    """Wall time per phase of a run [s] (:class:`oacfw.run.results.PhaseTimes` fields)."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.times[name] = self.times.get(name, 0.0) + now - self._t
        self._t = now


def _unreachable(scenario: str, trace: Trace, dt: float) -> str | None:
    """A warning if the task reference leaves the robot's reach (:func:`oacfw.model.robot.
    reach`, 1 mm tolerance): the run then "completes" with a tracking error no controller
    can remove.  ``None`` if it stays within reach (or the trace has no reference)."""
    from oacfw.model.robot import reach, sampled_reach

    try:
        ref = np.asarray(trace.ee_pos_des, float)
    except Exception:  # a trace without the column: nothing to check
        return None
    if ref.ndim != 2 or not len(ref):
        return None
    low, _ = sampled_reach()
    dist = np.linalg.norm(ref - low.centre, axis=1)
    k = int(np.argmax(dist))
    if not dist[k] > low.radius:  # surely within reach (NaN: not a position)
        return None
    limit = reach().radius + 1e-3
    if dist[k] <= limit:
        return None
    beyond = int(np.count_nonzero(dist > limit))
    return (f"scenario {scenario}'s reference is out of the robot's reach: at t = "
            f"{k * dt:.3g} s it is {np.round(ref[k], 3).tolist()} m, {dist[k]:.3f} m from the "
            f"shoulder (joint 2), and the end-effector reaches at most {limit - 1e-3:.3f} m "
            f"from it ({beyond} of {len(ref)} steps beyond): the tracking error cannot "
            f"vanish there; check the scenario's positions")


def _error(exc: BaseException, phase: str, step: int | None, prefix: str = "") -> ErrorInfo:
    return ErrorInfo(type=type(exc).__name__, message=prefix + str(exc), phase=phase,
                     step=step, traceback=traceback.format_exc(limit=8))


def _no_step(s_spec: PluginSpec, duration: float, rate: float) -> ParameterError:
    """The error for an episode shorter than half a control period (no step): it names
    ``scenario.duration`` (when the scenario has that parameter) and ``control_rate_hz``."""
    why = JointRule(f"an episode of at least one control period, {1.0 / rate:g} s at "
                    f"control_rate_hz={rate:g} (this is {duration * rate:.3g} of a step)")
    fields = [("scenario.duration", duration, why)] \
        if "duration" in s_spec.cls.Params.model_fields else []
    return ParameterError(f"scenario {s_spec.name}", [*fields, ("control_rate_hz", rate, why)])


def _size(n: int) -> str:
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"


def _check_memory(need: int, n_steps: int, duration: float, rate: float,
                  notes: list[str]) -> None:
    """Announce a large trace buffer before it is reserved; refuse one larger than RAM."""
    if need <= TRACE_WARN_BYTES:
        return
    try:
        ram = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        ram = None
    what = (f"{duration:g} s at {rate:g} Hz is {n_steps} steps: the trace buffer needs "
            f"{_size(need)}")
    if ram is not None and need > ram:
        raise RunError(f"{what}, more than this machine's {_size(ram)} of memory; "
                       f"shorten scenario.duration or lower control_rate_hz")
    msg = f"{what} of memory" + (f" (of {_size(ram)} here)" if ram else "")
    log.warning("oacfw: warning: %s; reserving it now", msg)
    notes.append(msg)


def invalid_result(spec_like: Mapping[str, Any], error: Exception,
                   run_id: str | None = None) -> RunResult:
    """A result for a run whose configuration was rejected (nothing ran).

    For a :class:`~oacfw.errors.ParameterError`, ``params`` of each plugin hold only the
    rejected values (``{}`` for a plugin whose parameters were not at fault), so tables
    label the run by what was wrong with it; otherwise they hold the raw values given.
    A ``seed`` or ``control_rate_hz`` that is not a number is stored as -1 (the error
    names the value given).
    """
    spec_like = spec_like if isinstance(spec_like, Mapping) else {}
    bad: dict[str, dict[str, Any]] = {}
    for path, value, _ in getattr(error, "problems", []):
        kind, _, field = str(path).partition(".")
        if kind in ("controller", "scenario", "plant") and field:
            bad.setdefault(kind, {})[field] = _jsonable(value)

    def info(kind: str) -> PluginInfo:
        c = spec_like.get(kind)
        c = c if isinstance(c, Mapping) else {}
        raw = c.get("params")
        params = bad.get(kind, {}) if bad else _jsonable(raw if isinstance(raw, Mapping)
                                                         else {})
        return PluginInfo(kind=kind, name=str(c.get("name", "?")), params=params)

    s_choice = spec_like.get("scenario")
    s_name = str(s_choice.get("name", "?") if isinstance(s_choice, Mapping) else "?")
    try:
        s_id = scenario_id(default_registry().get("scenario", s_name).cls)
    except ConfigError:  # an unknown scenario: no version to record
        s_id = None
    return RunResult(
        run_id=run_id or new_run_id(),
        oacfw_version=oacfw.__version__, host=HostInfo.current(),
        created_at=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        controller=info("controller"), scenario=info("scenario"), plant=info("plant"),
        scenario_id=s_id,
        seed=_number(spec_like.get("seed", 0), int),
        control_rate_hz=_number(spec_like.get("control_rate_hz", 1000.0), float),
        status="invalid", trace_file=None,
        error=ErrorInfo(type=type(error).__name__, message=str(error), phase="config"),
    )


def _number(value: Any, kind: type) -> Any:
    """``value`` as ``kind`` if it is a finite number of that kind, else -1."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return kind(-1)
    if isinstance(value, numbers.Integral):  # any size (np.isfinite fails above 2**64)
        return kind(value)
    if not math.isfinite(value) or (kind is int and value != int(value)):
        return kind(-1)
    return kind(value)


def _jsonable(value: Any) -> Any:
    """``value`` made JSON-safe: containers element-wise, a non-finite float or an object
    JSON cannot hold becomes its repr."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if np.isfinite(value) else repr(value)
    return repr(value)
