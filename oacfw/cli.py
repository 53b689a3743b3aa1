"""The ``oacfw`` command: Hydra composes a run from the installed plugins and runs it.

Every registered plugin becomes an entry of the Hydra config group of its kind at start-up
(``controller/<name>``, ``scenario/<name>``, ``plant/<name>``) holding ``name`` and its
parameter defaults, so a pip-installed plugin is addressable without shipping YAML.
"""

from __future__ import annotations

import logging
import re
import sys
from collections.abc import Sequence

from oacfw.errors import ConfigError, OacfwError
from oacfw.registry import Registry, default_registry
import oacfw.resolvers  # noqa: F401  (registers ${oacfw_installed:...} before Hydra composes)

log = logging.getLogger("oacfw")
GROUPS = ("controller", "scenario", "plant")
_exit_codes: list[int] = []


def register_configs(registry: Registry) -> None:
    """Store one Hydra config-group entry per registered controller, scenario and plant."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    for kind in GROUPS:
        for name in registry.names(kind):
            spec = registry.get(kind, name)
            defaults = spec.cls.Params().model_dump(mode="json")
            cs.store(group=kind, name=name, node={"name": name, **defaults})


def yaml_options(kind: str) -> set[str]:
    """Names of the YAML entries shipped in ``conf/<kind>/`` (plugin presets such as the
    suite's ``crossing_faults``), which are valid choices besides the plugin names."""
    from importlib.resources import files

    folder = files("oacfw.conf") / kind
    if not folder.is_dir():
        return set()
    return {f.name[:-5] for f in folder.iterdir() if f.name.endswith(".yaml")}


_OVERRIDE = re.compile(r"^\+{0,2}(controller|scenario|plant)=(.*)$")


def check_overrides(argv: Sequence[str], registry: Registry) -> None:
    """Reject unknown plugin names and a missing controller/scenario before Hydra runs.

    Hydra would report these too, but as a config-search failure; here the message lists
    the known plugins and suggests the nearest name.
    """
    given = set()
    for arg in argv:
        m = _OVERRIDE.match(arg)
        if not m:
            continue
        kind, value = m.groups()
        given.add(kind)
        if "(" in value or "${" in value:  # sweep functions (choice, range...): Hydra checks
            continue
        presets = yaml_options(kind)
        for name in filter(None, (v.strip() for v in value.split(","))):
            if name not in presets:
                registry.get(kind, name)
    if any(re.match(r"^\+{0,2}experiment=", a) for a in argv):
        return  # an experiment config (conf/experiment/) chooses the plugins; Hydra checks
    if any(a in _INFO_FLAGS or a.startswith(("--info", "--cfg")) for a in argv):
        return  # Hydra's help and config printing need no run
    for kind in ("controller", "scenario"):
        if kind not in given:
            known = ", ".join(registry.names(kind))
            raise ConfigError(f"No {kind} chosen. Add +{kind}=<name>; known {kind}s: {known}.")


_INFO_FLAGS = ("--help", "-h", "--hydra-help", "--cfg", "-c", "--info", "-i")
_PARAM = re.compile(r"^(controller|scenario|plant)\.[A-Za-z_][\w.]*=")


def rewrite_overrides(argv: Sequence[str]) -> list[str]:
    """Turn ``scenario.duration=5`` into ``++scenario.duration=5``.

    Hydra composes a sweep's base config without the swept groups, so a plain override of a
    group's parameter fails there ("Key 'scenario' is not in struct").  Forcing it is safe:
    the plugin's pydantic model rejects unknown parameter names anyway.
    """
    return [f"++{a}" if _PARAM.match(a) else a for a in argv]


def _spec_dict(cfg) -> dict:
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
    }


_PER_JOINT = re.compile(r"_q[1-7]$")


def _format_result(result, out_dir: str) -> str:
    head = (f"{result.controller.name} on {result.scenario.name} ({result.plant.name}): "
            f"{result.status}")
    if result.termination:
        head += f" ({result.termination})"
    if result.error:
        head += f": {result.error.type}: {result.error.message}"
    lines = [head]
    if result.compute_time:
        ct = result.compute_time
        lines.append(f"  {result.n_steps} steps, wall {result.wall_time_s:.2f} s, controller "
                     f"step p50 {ct.p50_us:.0f} us / p99 {ct.p99_us:.0f} us, "
                     f"QP fallbacks {result.qp_fallbacks}")
    detail = [k for k in result.metrics if _PER_JOINT.search(k)]
    for key, val in result.metrics.items():
        if key in detail:
            continue
        info = result.metric_info.get(key)
        arrow = {"lower": "↓", "higher": "↑"}.get(info.direction, "") if info else ""
        unit = f" [{info.unit}]" if info else ""
        shown = "n/a" if val is None else f"{val:.6g}"
        lines.append(f"  {key:28s} {shown:>12s}{unit} {arrow}")
    if detail:
        lines.append(f"  (+{len(detail)} per-joint values in result.json)")
    lines.append(f"  -> {out_dir}")
    return "\n".join(lines)


def _task(cfg) -> None:
    from hydra.core.hydra_config import HydraConfig

    from oacfw.runner import RunSpec, invalid_result, run

    out_dir = HydraConfig.get().runtime.output_dir
    spec_like = _spec_dict(cfg)
    try:
        result = run(RunSpec.model_validate(spec_like), out_dir)
    except ConfigError as exc:
        from pathlib import Path

        invalid_result(spec_like, exc).save(Path(out_dir) / "result.json")
        print(f"oacfw: error: {exc}", file=sys.stderr)
        _exit_codes.append(2)
        return
    print(_format_result(result, out_dir))
    _exit_codes.append(0 if result.status in ("completed", "terminated") else 1)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``oacfw``; returns the process exit code."""
    import hydra

    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        registry = default_registry()
        check_overrides(argv, registry)
        register_configs(registry)
    except OacfwError as exc:
        print(f"oacfw: error: {exc}", file=sys.stderr)
        return 2
    hydra_main = hydra.main(version_base="1.3", config_path="pkg://oacfw.conf",
                            config_name="config")(_task)
    _exit_codes.clear()
    saved = sys.argv
    sys.argv = [saved[0] if saved else "oacfw", *rewrite_overrides(argv)]
    try:
        hydra_main()
    finally:
        sys.argv = saved
    return max(_exit_codes, default=0)


def plugins_main(argv: Sequence[str] | None = None) -> int:
    """``oacfw-plugins``: list every installed plugin with its origin and parameters."""
    registry = default_registry()
    for spec in registry:
        fields = spec.cls.Params.model_fields
        print(f"{spec.kind:10s} {spec.name:12s} {spec.origin}")
        for fname, f in fields.items():
            print(f"{'':24s}{fname} = {f.default!r}  {f.description or ''}")
    return 0


def _entry() -> None:
    sys.exit(main())


def _plugins_entry() -> None:
    sys.exit(plugins_main())
