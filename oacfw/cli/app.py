"""The ``oacfw`` command: Hydra composes a run from the installed plugins and runs it.

Every registered plugin becomes an entry of the Hydra config group of its kind at start-up
(``controller/<name>``, ``scenario/<name>``, ``plant/<name>``) holding ``name`` and its
parameter defaults, so a pip-installed plugin is addressable without shipping YAML.
"""

from __future__ import annotations

import functools
import logging
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, model_validator

from oacfw.errors import ConfigError, OacfwError, PluginDefinitionError
from oacfw.cli.help import load_registry, main_help, version_text
from oacfw.cli.overrides import check_overrides
from oacfw.cli.pipe import emit
from oacfw.cli.plugins import main as plugins_main
from oacfw.registry import Registry

log = logging.getLogger("oacfw")
GROUPS = ("controller", "scenario", "plant")
_exit_codes: list[int] = []


def register_configs(registry: Registry) -> None:
    """Store one Hydra config-group entry per registered controller, scenario and plant."""
    from hydra.core.config_store import ConfigStore

    import oacfw.cli.resolvers  # noqa: F401  (registers ${oacfw_installed:...} before Hydra composes)

    register_plugins()  # hydra/sweeper=oacfw, hydra/launcher=oacfw_joblib: the defaults
    cs = ConfigStore.instance()
    for kind in GROUPS:
        for name in registry.names(kind):
            try:
                spec = registry.get(kind, name)
            except PluginDefinitionError as exc:  # its defaults fail: not a choice, said once
                print(f"oacfw: warning: {exc}; it is skipped", file=sys.stderr)
                continue
            defaults = spec.cls.Params().model_dump(mode="json")
            cs.store(group=kind, name=name, node={"name": name, **defaults})


_PARAM = re.compile(r"^(controller|scenario|plant)\.[A-Za-z_][\w.]*=")


def rewrite_overrides(argv: Sequence[str]) -> list[str]:
    """Turn ``scenario.duration=5`` into ``++scenario.duration=5``.

    Hydra composes a sweep's base config without the swept groups, so a plain override of a
    group's parameter fails there ("Key 'scenario' is not in struct").  Forcing it is safe:
    the plugin's pydantic model rejects unknown parameter names anyway.
    """
    return [f"++{a}" if _PARAM.match(a) else a for a in argv]


def spec_dict(cfg) -> dict:
    """The run-spec dictionary (:class:`oacfw.run.runner.RunSpec` fields) of a composed config."""
    from omegaconf import OmegaConf

    raw = OmegaConf.to_container(cfg, resolve=True)

    def choice(kind: str) -> dict:
        node = dict(raw.get(kind) or {})
        return {"name": node.pop("name", None), "params": node}

    return {
        "controller": choice("controller"), "scenario": choice("scenario"),
        "plant": choice("plant"), "seed": raw.get("seed", 0),
        "control_rate_hz": raw.get("control_rate_hz", 1000.0),
        "metrics": raw.get("metrics"), "save_trace": raw.get("save_trace", True),
        "trace_storage": raw.get("trace_storage", "compact"),
    }


class _Options(BaseModel):
    """The CLI's run options (top-level keys of ``conf/config.yaml``, not part of a run's
    configuration or its hash)."""

    model_config = ConfigDict(extra="ignore", defer_build=True)  # built by a run, not --help
    resume: bool = Field(False, description="skip runs whose result.json is complete with "
                         "the same config hash; redo the others")
    overwrite: bool = Field(False, description="write into a directory holding another "
                            "run's results")
    view: bool = Field(False, description="also write the run's web replay, replay.html in "
                       "its directory (oacfw-view)")
    save_trace: bool = Field(True, description="the run's save_trace (its configuration's): "
                             "view needs the trace")

    @model_validator(mode="after")
    def _replay_needs_the_trace(self):
        if self.view and not self.save_trace:
            raise ValueError("view=true draws the replay from the trace, so it needs "
                             "save_trace=true")
        return self


def _options(cfg) -> _Options:
    import pydantic

    from oacfw.errors import ParameterError
    from oacfw.params import problems_of

    raw = {k: cfg.get(k) for k in ("resume", "overwrite", "view", "save_trace")
           if cfg.get(k) is not None}
    try:
        return _Options.model_validate(raw)
    except pydantic.ValidationError as exc:
        raise ParameterError("the run options", problems_of(_Options, exc)) from None


def to_yaml(cfg) -> str:
    """The text of ``OmegaConf.to_yaml(cfg)``, emitted by libyaml when PyYAML has it.

    OmegaConf dumps through PyYAML's pure-Python emitter (``yaml.Dumper``); this dumps the
    same container, with OmegaConf's own string representer (quotes on strings that would
    read back as a bool, int or float), through ``yaml.CDumper``: the same representer and
    resolver, libyaml's emitter.  ``hydra.yaml`` of a sweep job: 14 ms -> 5 ms (AMD EPYC),
    written for every job.  Without libyaml it is ``OmegaConf.to_yaml`` itself.
    """
    import yaml
    from omegaconf import OmegaConf
    from omegaconf._utils import get_omega_conf_dumper

    if not getattr(yaml, "__with_libyaml__", False):
        return OmegaConf.to_yaml(cfg)
    return yaml.dump(OmegaConf.to_container(cfg, enum_to_str=True), Dumper=_c_dumper(
        get_omega_conf_dumper()), default_flow_style=False, allow_unicode=True,
        sort_keys=False)


@functools.cache
def _c_dumper(omegaconf_dumper: type) -> type:
    """``yaml.CDumper`` with the string representer of OmegaConf's dumper."""
    import yaml

    class _OmegaConfCDumper(yaml.CDumper):
        pass

    _OmegaConfCDumper.add_representer(str, omegaconf_dumper.str_representer)
    return _OmegaConfCDumper


def _save_hydra_files(cfg, out_dir: Path) -> None:
    """``.hydra/{config,hydra,overrides}.yaml`` as Hydra writes them, atomically."""
    from hydra.core.hydra_config import HydraConfig

    from oacfw.run.files import write_text_atomic

    hydra_cfg = HydraConfig.instance().cfg
    sub = out_dir / ".hydra"
    sub.mkdir(parents=True, exist_ok=True)
    write_text_atomic(sub / "config.yaml", to_yaml(cfg))
    write_text_atomic(sub / "hydra.yaml", to_yaml(hydra_cfg))
    write_text_atomic(sub / "overrides.yaml", to_yaml(hydra_cfg.hydra.overrides.task))


def _already_complete(out_dir: Path, spec_like: dict):
    """The complete result in ``out_dir`` if it has the configuration hash of ``spec_like``.

    Raises:
        RunDirectoryInUseError: that result was made by other versions than those installed
            now (oacfw's, or a plugin distribution's): resuming would mix two releases of a
            controller in one sweep, and running it again would replace a result.
    """
    import oacfw
    from oacfw.registry import default_registry
    from oacfw.run.results import RunResult
    from oacfw.run.runner import Resolved, validate_spec

    if not (out_dir / "result.json").is_file():
        return None
    try:
        done = RunResult.load(out_dir / "result.json")
        res = Resolved(validate_spec(spec_like), default_registry())
    except OacfwError:
        return None
    if not (done.complete and done.config_hash == res.config_hash()):
        return None
    changed = [f"{kind} {now.name} {old.version} -> {now.version}" for kind in
               ("controller", "scenario", "plant")
               if (old := getattr(done, kind)).version != (now := res.info(kind)).version]
    if done.oacfw_version != oacfw.__version__:
        changed.append(f"oacfw {done.oacfw_version} -> {oacfw.__version__}")
    if changed:
        from oacfw.errors import RunDirectoryInUseError

        raise RunDirectoryInUseError(out_dir, done.run_id, (
            f"run directory {out_dir} holds a complete result of this configuration (run "
            f"{done.run_id}) made by other versions ({', '.join(changed)}); resume=true "
            f"would mix two releases in one sweep, so it was left as it is. Sweep into "
            f"another directory (hydra.sweep.dir=...), or replace it with overwrite=true."))
    return done


def _task(cfg) -> int:
    """Run one job; never raises (a sweep must reach its leaderboard).  Its exit code is
    recorded for this process and returned: Hydra hands it back to the sweeper as the job's
    ``return_value``, whichever process or machine ran the job."""
    code = _job(cfg)
    _exit_codes.append(code)
    return code


def _job(cfg) -> int:
    """One job (:func:`_task`); its exit code (docs/reliability.md)."""
    from hydra.core.hydra_config import HydraConfig

    from oacfw.errors import RunDirectoryInUseError, RunError
    from oacfw.run.rundir import claim, new_run_id, release
    from oacfw.run.runner import invalid_result, run, validate_spec

    out_dir = Path(HydraConfig.get().runtime.output_dir)
    run_id = new_run_id()
    spec_like: dict = {}
    claimed = False
    try:
        spec_like = spec_dict(cfg)
        opts = _options(cfg)
        if opts.resume and (done := _already_complete(out_dir, spec_like)) is not None:
            emit(f"{done.controller.name} on {done.scenario.name}: {done.status} already "
                 f"(run {done.run_id}), skipped (resume=true)\n  -> {out_dir}")
            return 0
        claim(out_dir, run_id, overwrite=opts.overwrite, takeover=opts.resume)
        claimed = True
        _save_hydra_files(cfg, out_dir)
        result = run(validate_spec(spec_like), out_dir, run_id=run_id)
    except KeyboardInterrupt as exc:  # Ctrl-C: the runner wrote what the run did; stop
        kept = ("the run's trace so far and its result (failed, KeyboardInterrupt) are in"
                if getattr(exc, "result", None) is not None else "no result was written into")
        print(f"oacfw: interrupted (Ctrl-C): {kept} {out_dir}", file=sys.stderr)
        exc.reported = True
        raise
    except RunDirectoryInUseError as exc:  # someone else's directory: write nothing there
        print(f"oacfw: error: {exc}", file=sys.stderr)
        return 2
    except ConfigError as exc:
        print(f"oacfw: error: {exc}", file=sys.stderr)
        try:  # an invalid run is listed as such, in a directory of its own only
            if not claimed:
                claim(out_dir, run_id)
            invalid_result(spec_like, exc, run_id).save(out_dir / "result.json")
            release(out_dir, run_id)
        except (OacfwError, OSError):
            pass
        return 2
    except RunError as exc:  # the directory cannot be written, result.json lost...
        print(f"oacfw: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # an oacfw bug or a lost disk: say where, keep the sweep going
        import traceback

        print(f"oacfw: error: the run in {out_dir} failed outside the episode: "
              f"{type(exc).__name__}: {exc}", file=sys.stderr)
        traceback.print_exc(limit=6, file=sys.stderr)
        return 1
    from hydra.types import RunMode

    from oacfw.cli.summary import headline, title

    # in a sweep one line per run (the leaderboard has the numbers); a single run: the
    # headline block (every metric: oacfw show RUN); either way each metric that could not
    # be computed, which fails the run's exit code
    errors = [f"  error: metric {name} could not be computed: {why}"
              for name, why in result.metric_errors.items()]
    shown = (title(result) + f" -> {out_dir}" if HydraConfig.get().mode == RunMode.MULTIRUN
             else headline(result, out_dir))
    emit("\n".join([shown, *errors]))  # (a reader gone: the sweep goes on, silenced)
    return 0 if result.complete and not result.metric_errors else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``oacfw``; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["show"]:  # not an override (no "="): oacfw show RUN...
        from oacfw.cli.summary import show_main

        return show_main(argv[1:])
    try:
        registry = load_registry("oacfw")
        if {"--help", "-h", "--version"} & set(argv):
            print(version_text(registry) if "--version" in argv else main_help(registry))
            return 0
        check_override_syntax(argv)
        check_overrides(argv, registry)
        register_configs(registry)
    except OacfwError as exc:
        print(f"oacfw: error: {exc}", file=sys.stderr)
        return 2
    import hydra

    from oacfw.sweep import progress as sweep

    hydra_main = hydra.main(version_base="1.3", config_path="pkg://oacfw.conf",
                            config_name="config")(_task)
    _exit_codes.clear()
    sweep._last.clear()
    saved = sys.argv
    sys.argv = [saved[0] if saved else "oacfw", *rewrite_overrides(argv)]
    # a sweep's runs may run in other processes (joblib, Ray, SLURM): its outcome is read
    # from their result.json files (oacfw.sweep.progress)
    try:
        hydra_main()
    except SystemExit as exc:  # Hydra reports its own errors, then exits 1
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if code and not _exit_codes and not sweep.started():  # Hydra refused the config
            return 2
        if code:
            return max(code, *_exit_codes, sweep.last_exit_code() or 0)
        if not _exit_codes and sweep.last_exit_code() is None:
            return 0
    finally:
        sys.argv = saved
    return max([*_exit_codes, sweep.last_exit_code() or 0])


#: Hydra's flags that take a value (the value is not an override)
_VALUE_FLAGS = ("--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name",
                "-cn", "--config-dir", "-cd", "--info", "-i", "--experimental-rerun",
                "--shell-completion", "-sc")


def check_override_syntax(argv: Sequence[str]) -> None:
    """Parse every override with Hydra's grammar before Hydra runs, so that a malformed
    one is reported as the user typed it (exit 2), not as the rewritten form."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    parser = OverridesParser.create()
    skip = False
    for arg in argv:
        if skip or arg.startswith("-"):
            skip = not skip and arg in _VALUE_FLAGS
            continue
        try:
            parser.parse_overrides([arg])
        except HydraException as exc:
            lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip() and not
                     ln.startswith(("See https", "Error parsing override"))]
            why = lines[0].split(" expecting ")[0] if lines else "not an override"
            raise ConfigError(
                f"malformed override {arg!r}: {why}. An override is key=value, +key=value "
                f"(add a key), ++key=value (add or replace) or ~key (delete); quote values "
                f"with spaces or special characters, e.g. 'key=\"a b\"'.") from None


#: exit code after Ctrl-C (128 + SIGINT, the shell's)
INTERRUPTED = 130


def register_plugins() -> None:
    """Make ``hydra/sweeper=oacfw`` and ``hydra/launcher=oacfw_joblib`` known to Hydra in
    this process.

    Hydra finds plugins by walking the ``hydra_plugins`` namespace package, which an
    editable install (``pip install -e .``, a path hook) hides from it; importing the module
    stores its config and :meth:`Plugins.register` adds the class, so the plugins work
    however oacfw was installed.
    """
    from hydra.core.plugins import Plugins

    plugins = Plugins.instance()  # first: its scan re-executes the modules it finds
    from hydra_plugins.oacfw_launcher.oacfw_launcher import OacfwJoblibLauncher
    from hydra_plugins.oacfw_sweeper.oacfw_sweeper import OacfwSweeper

    plugins.register(OacfwSweeper)
    plugins.register(OacfwJoblibLauncher)
