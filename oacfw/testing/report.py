"""What a conformance check found: one :class:`Finding` per check, gathered in a :class:`Report`."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Literal

from oacfw.errors import ConformanceError, ConformanceWarning

Level = Literal["fail", "warn", "info"]


@dataclass(frozen=True)
class Finding:
    """One result of a check.

    Attributes:
        check: short name of the check (``"shape"``, ``"eq2_bounds"``, ``"determinism"``...).
        level: ``"fail"`` (the plugin does not conform), ``"warn"`` (it conforms, but see
            the message) or ``"info"`` (a measurement, e.g. the step time).
        message: what was seen and what to change.
    """

    check: str
    level: Level
    message: str


@dataclass
class Report:
    """All findings of one plugin's conformance check.

    Attributes:
        kind: ``controller``, ``scenario``, ``plant`` or ``metric``.
        name: the plugin's registry name.
        findings: in the order the checks ran.
        passed: names of the checks that ran and found nothing wrong.
        repeats: check -> number of further failures of it after the first one kept.
    """

    kind: str
    name: str
    findings: list[Finding] = field(default_factory=list)
    passed: list[str] = field(default_factory=list)
    repeats: dict[str, int] = field(default_factory=dict)
    #: check -> what each further failure was about (its message up to the first ';')
    repeated: dict[str, list[str]] = field(default_factory=dict)

    def fail(self, check: str, message: str) -> None:
        """Record a failure; only the first of each check is kept (later ones counted and
        named by what they were about)."""
        if check in self.failed_checks:
            self.repeats[check] = self.repeats.get(check, 0) + 1
            about = message.split(";")[0].strip()
            about = about if len(about) <= 100 else about[:99] + "…"
            seen = self.repeated.setdefault(check, [])
            if about not in seen:
                seen.append(about)
            return
        self.findings.append(Finding(check, "fail", message))

    def _more(self, check: str) -> str:
        """`` (2 more like it: field 'b' has no description; field 'c' ...)``."""
        n = self.repeats.get(check)
        if not n:
            return ""
        about = self.repeated.get(check, [])
        shown = "; ".join(about[:3]) + (f"; and {len(about) - 3} more" if len(about) > 3
                                        else "")
        return f" ({n} more like it: {shown})"

    def warn(self, check: str, message: str) -> None:
        self.findings.append(Finding(check, "warn", message))

    def info(self, check: str, message: str) -> None:
        self.findings.append(Finding(check, "info", message))

    def ok(self, check: str) -> None:
        """Record that ``check`` ran and passed (unless it already failed)."""
        if check not in self.failed_checks:
            self.passed.append(check)

    @property
    def failures(self) -> list[Finding]:
        return [f for f in self.findings if f.level == "fail"]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.level == "warn"]

    @property
    def failed_checks(self) -> set[str]:
        return {f.check for f in self.failures}

    @property
    def conforms(self) -> bool:
        """True when no check failed (warnings allowed)."""
        return not self.failures

    def format(self) -> str:
        """A human-readable account: verdict line, then one line per finding."""
        verdict = "conforms" if self.conforms else f"FAILS {len(self.failures)} check(s)"
        lines = [f"{self.kind} {self.name}: {verdict}"]
        for f in self.findings:
            tag = {"fail": "FAIL", "warn": "warn", "info": "info"}[f.level]
            lines.append(f"  {tag} [{f.check}] {f.message}"
                         + (self._more(f.check) if f.level == "fail" else ""))
        if self.passed:
            lines.append(f"  passed: {', '.join(dict.fromkeys(self.passed))}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.format()

    def raise_on_failure(self) -> Report:
        """Emit warnings for ``warn`` findings; raise :class:`ConformanceError` on failures."""
        for f in self.warnings:
            warnings.warn(f"{self.kind} {self.name} [{f.check}]: {f.message}",
                          ConformanceWarning, stacklevel=3)
        if self.failures:
            raise ConformanceError(self)
        return self
