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

    def fail(self, check: str, message: str) -> None:
        """Record a failure; only the first of each check is kept (later ones counted)."""
        if check in self.failed_checks:
            self.repeats[check] = self.repeats.get(check, 0) + 1
            return
        self.findings.append(Finding(check, "fail", message))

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
            more = self.repeats.get(f.check) if f.level == "fail" else None
            lines.append(f"  {tag} [{f.check}] {f.message}"
                         + (f" ({more} more like it)" if more else ""))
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
