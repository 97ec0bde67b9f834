"""The check report: one result per check (pass / warn / fail with its numbers), as Markdown or JSON."""

from __future__ import annotations

import enum
import json
from dataclasses import dataclass, field
from typing import Any


class Status(enum.Enum):
    """Outcome of a check, ordered pass < warn < fail."""

    PASS = "pass"
    WARN = "warn"
    FAIL = "fail"

    @property
    def rank(self) -> int:
        return ("pass", "warn", "fail").index(self.value)

    @staticmethod
    def worst(statuses) -> Status:
        return max(statuses, key=lambda status: status.rank, default=Status.PASS)


@dataclass(frozen=True)
class CheckResult:
    """One check's verdict.

    ``numbers`` holds the figures the verdict rests on (JSON-ready: numbers, strings, lists,
    dicts); ``details`` are further lines for people (what fails, what to do).
    """

    check: str
    title: str
    status: Status
    summary: str
    numbers: dict[str, Any] = field(default_factory=dict)
    details: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "check": self.check,
            "title": self.title,
            "status": self.status.value,
            "summary": self.summary,
            "numbers": self.numbers,
            "details": list(self.details),
        }


@dataclass(frozen=True)
class CheckReport:
    """Every check of one marker or library, and the farthest distance at which all range checks pass."""

    subject: str
    results: tuple[CheckResult, ...]
    farthest_pass_m: float | None
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def status(self) -> Status:
        return Status.worst(result.status for result in self.results)

    @property
    def failed(self) -> tuple[CheckResult, ...]:
        return tuple(result for result in self.results if result.status is Status.FAIL)

    def result(self, check: str) -> CheckResult:
        """The result of the check named ``check`` (e.g. ``"code-distance"``)."""
        for result in self.results:
            if result.check == check:
                return result
        raise KeyError(check)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "glintdesign.check-report",
            "version": 1,
            "subject": self.subject,
            "status": self.status.value,
            "farthest_pass_m": self.farthest_pass_m,
            "settings": self.settings,
            "checks": [result.to_dict() for result in self.results],
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, ensure_ascii=False)

    def to_markdown(self) -> str:
        """A Markdown report: a table of verdicts, then each check's numbers and details."""
        far = "none" if self.farthest_pass_m is None else f"{self.farthest_pass_m:.2f} m"
        lines = [
            f"# Check report: {self.subject}",
            "",
            f"Overall: **{self.status.value.upper()}**. Farthest distance at which every range check passes: **{far}**.",
            "",
            "| check | status | summary |",
            "| --- | --- | --- |",
            *(f"| {r.title} | {r.status.value.upper()} | {r.summary} |" for r in self.results),
        ]
        for result in self.results:
            lines += ["", f"## {result.title}: {result.status.value.upper()}", "", result.summary]
            if result.details:
                lines += ["", *(f"- {line}" for line in result.details)]
            if result.numbers:
                lines += ["", "```json", json.dumps(result.numbers, indent=2, ensure_ascii=False), "```"]
        return "\n".join(lines) + "\n"
