"""``oacfw-plugins``: list, show and check the installed plugins.

Exit codes: 0 success; 1 ``check`` found a plugin that does not conform; 2 an unknown
name, a name two plugins clash on, or (``list``) any clash among the installed plugins.
"""

from __future__ import annotations

import argparse
import inspect
import sys
import textwrap
from collections.abc import Sequence
from typing import Any

from oacfw.errors import OacfwError, UnknownPluginError
from oacfw.cli.help import guide, load_registry
from oacfw.params import field_bounds, field_default, type_name
from oacfw.cli.overrides import syntax
from oacfw.registry import KINDS, PluginSpec, Registry

PROG = "oacfw-plugins"


def _parser() -> argparse.ArgumentParser:
    fill = textwrap.fill
    p = argparse.ArgumentParser(
        prog=PROG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description=fill("List, show and check the installed oacfw plugins (from the "
                         "entry-point groups oacfw.controllers, oacfw.scenarios, oacfw.plants, "
                         "oacfw.metrics). Without a command: list."),
        epilog=fill("exit codes: 0 ok; 1 a checked plugin does not conform; 2 unknown name, a "
                    "name two plugins clash on, or (list) any clash.") + "\n\n"
        f"Writing a plugin (installed with oacfw):\n  {guide('plugins.md')}")
    sub = p.add_subparsers(dest="command")
    ls = sub.add_parser("list", help="every installed plugin, its origin and parameters")
    ls.add_argument("--kind", choices=list(KINDS), help="only plugins of this kind")
    ls.add_argument("--verbose", "-v", action="store_true",
                    help="also every entry point found, what it registered and why one "
                    "registered nothing (a near-miss group, a hook without @oacfw.hookimpl)")
    show = sub.add_parser("show", help="one plugin: docstring, parameters with bounds and "
                          "units, how to choose it")
    show.add_argument("name")
    show.add_argument("--kind", choices=list(KINDS), help="when several kinds use the name")
    check = sub.add_parser("check", help="run the oacfw.testing conformance checks on a "
                           f"plugin (see {guide('plugins.md')}, 'Testing with oacfw.testing')")
    check.add_argument("name")
    check.add_argument("--kind", choices=list(KINDS), help="when several kinds use the name")
    check.add_argument("--param", "-p", action="append", default=[], metavar="KEY=VALUE",
                       help="check with this parameter value (repeatable)")
    return p


def _listing(registry: Registry, kind: str | None, verbose: bool = False) -> str:
    lines = []
    for spec in registry:
        if kind and spec.kind != kind:
            continue
        lines.append(f"{spec.kind:10s} {spec.name:12s} {spec.origin}")
        for fname, f in spec.cls.Params.model_fields.items():
            lines.append(f"{'':24s}{fname} = {field_default(f)!r}  {f.description or ''}")
    for (k, name), err in registry.blocked.items():
        if not kind or k == kind:
            lines.append(f"{k:10s} {name:12s} UNUSABLE: {err}")
    if verbose:
        lines += ["", "entry points (group: name = module, distribution -> what it registered):"]
        for info in registry.entry_points:
            got = ", ".join(info.registered) if info.registered else (
                f"FAILED: {registry.broken[info.where]}" if info.where in registry.broken
                else f"NOTHING: {info.problem}")
            lines.append(f"  {info.group}: {info.name} = {info.value}, {info.distribution}"
                         f" -> {got}")
    return "\n".join(lines)


def _show(spec: PluginSpec) -> str:
    cls = spec.cls
    doc = inspect.cleandoc(cls.__doc__ or "(no docstring)")
    lines = [f"{spec.kind} {spec.name}", f"  class: {cls.__module__}.{cls.__qualname__}",
             f"  distribution: {spec.distribution or '(registered directly)'} "
             f"{spec.version or ''}".rstrip(), ""]
    lines += ["  " + ln for ln in doc.splitlines()] + [""]
    fields = cls.Params.model_fields
    if spec.kind == "metric":
        lines.append("  scalars (unit, better, aggregation across seeds):")
        lines += [f"    {s.name}  [{s.unit}]  {s.direction}  {s.aggregation}  {s.description}"
                  for s in cls.scalars]
        lines.append(f"  choose with metrics=[{spec.name},...] (default: every installed metric)")
    else:
        choose = syntax(spec.kind).replace("<name>", spec.name)
        lines.append(f"  choose with {choose}; set a parameter with {spec.kind}.<param>=<value>")
    if fields:
        lines.append("  parameters:")
    for fname, f in fields.items():
        bounds = field_bounds(f)
        lines.append(f"    {fname}: {type_name(f.annotation)} = {field_default(f)!r}{f'  ({bounds})' if bounds else ''}")
        if f.description:
            lines.append(f"        {f.description}")
    return "\n".join(lines)


def _specs(registry: Registry, name: str, kind: str | None, command: str) -> list[PluginSpec]:
    """The plugins named ``name`` (of ``kind``); ``check`` reports defaults that fail as a
    non-conformance (oacfw.testing's ``params`` check), the other commands refuse them."""
    kinds = [kind] if kind else [k for k in KINDS
                                 if name in registry.names(k) or (k, name) in registry.blocked]
    if not kinds:
        known = sorted({s.name for s in registry})
        err = UnknownPluginError("plugin", name, known, choose_with=f"{PROG} {command} <name>")
        err.args = (err.args[0] + registry.hints(),)
        raise err
    return [registry.get(k, name, check_defaults=command != "check") for k in kinds]


def _params(pairs: list[str]) -> dict[str, Any] | None:
    """``--param KEY=VALUE`` pairs as values, read as ``oacfw`` reads an override's value
    (Hydra's grammar: ``hit_time=[0.3,0.6]`` is a list, ``rho=0.3`` a float, ``a=b`` text)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    if not pairs:
        return None
    parser = OverridesParser.create()
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise OacfwError(f"--param {pair!r}: expected KEY=VALUE")
        try:
            parsed = parser.parse_override(f"{key.strip()}={value}")
        except HydraException as exc:
            raise OacfwError(f"--param {pair!r}: the value is not one `oacfw` reads "
                             f"({str(exc).splitlines()[0]}); lists are [a,b], text with "
                             f"spaces is quoted") from None
        if parsed.is_sweep_override():
            raise OacfwError(f"--param {pair!r}: one value, not a sweep; a list is [a,b]")
        out[key.strip()] = parsed.value()
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``oacfw-plugins``; returns the exit code."""
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    registry = load_registry(PROG)
    try:
        if args.command in (None, "list"):
            print(_listing(registry, getattr(args, "kind", None),
                           getattr(args, "verbose", False)))
            return 2 if registry.blocked else 0
        elif args.command == "show":
            specs = _specs(registry, args.name, args.kind, args.command)
            print("\n\n".join(_show(s) for s in specs))
        else:
            from oacfw.params import validate_params
            from oacfw.testing import check_plugin

            specs = _specs(registry, args.name, args.kind, args.command)
            params = _params(args.param)
            ok = True
            for spec in specs:
                given = None if params is None else validate_params(
                    spec.cls.Params, params, spec.kind, f"{spec.kind} {spec.name}")
                (report,) = check_plugin(spec.name, spec.kind, given, raise_on_failure=False,
                                         registry=registry)
                print(report.format())
                ok = ok and report.conforms
            if not ok:
                return 1
    except OacfwError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    return 0
