"""What ``check_task`` found: one finding per thing checked, and the table a person reads."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

# The report's sections, in the order the table shows them.
SECTIONS = {
    "states": "states sampled",
    "default": "default φ/R",
    "features": "features",
    "terms": "terms",
    "genome": "default genome",
    "gamma": "gamma",
    "success": "success contract",
    "robot": "robot mode",
}
STATUSES = ("ok", "fail", "note", "skip")  # note: worth knowing, not wrong; skip: not run


@dataclass
class Finding:
    """One check: ``name`` is what was checked (a hint's name, ``success``...), ``field``
    the part of it (``size``, ``expression``, ``potential``...), ``detail`` what was seen."""

    section: str
    name: str
    field: str
    status: str
    detail: str

    def __post_init__(self):
        assert self.section in SECTIONS and self.status in STATUSES, (self.section, self.status)


@dataclass
class TaskReport:
    task: str  # the task's name, or what was asked for when it did not load
    source: str  # the name or file path it was loaded from
    family: str = ""
    findings: list[Finding] = field(default_factory=list)
    seconds: float = 0.0

    def add(self, section: str, name: str, field: str, status: str, detail: str) -> Finding:
        found = Finding(section, name, field, status, detail)
        self.findings.append(found)
        return found

    def of(self, section: str) -> list[Finding]:
        return [f for f in self.findings if f.section == section]

    @property
    def failures(self) -> list[Finding]:
        return [f for f in self.findings if f.status == "fail"]

    @property
    def passed(self) -> bool:
        return not self.failures

    def to_dict(self) -> dict:
        return {**asdict(self), "passed": self.passed}


def _summary(found: list[Finding]) -> str:
    """One cell: counts for hint sections, else the findings' own words."""
    fails = [f for f in found if f.status == "fail"]
    if not found:
        return "-"
    if all(f.status == "skip" for f in found):
        return "skipped: " + found[0].detail
    if found[0].section in ("features", "terms", "robot"):
        checked = {f.name for f in found if f.status in ("ok", "fail")}
        broken = sorted({f.name for f in fails})
        text = f"{len(checked) - len(broken)} ok / {len(broken)} broken"
        return text + (f" ({', '.join(broken)})" if broken else "")
    if fails:
        return "; ".join(f.detail for f in fails)
    notes = sum(f.status == "note" for f in found)
    text = "; ".join(f.detail for f in found if f.status == "ok")
    return text + (f"; {notes} note(s) below" if notes else "")


def _line(f: Finding) -> str:
    return f"    {f.status.upper():4s} {f.section}.{f.name} [{f.field}]: {f.detail}"


def format_report(report: TaskReport) -> str:
    """The short table ``limen check-task`` prints: a row per section, then every failure
    and note with the hint and field it concerns."""
    rows = [f"check-task {report.task} ({report.source}, family {report.family or '-'})"]
    for section, title in SECTIONS.items():
        found = report.of(section)
        mark = "FAIL" if any(f.status == "fail" for f in found) else (
            "ok" if any(f.status == "ok" for f in found) else "-")
        rows.append(f"  {title:17s} {mark:4s} {_summary(found)}")
    details = [f for f in report.findings if f.status in ("fail", "note")]
    if details:
        rows.append("  details:")
        rows += [_line(f) for f in details]
    verdict = "PASS" if report.passed else f"FAIL: {len(report.failures)} problem(s)"
    rows.append(f"{verdict} in {report.seconds:.1f} s")
    return "\n".join(rows)
