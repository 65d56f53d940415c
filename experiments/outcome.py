"""A run's verdict: the outcome of each stage and of the whole run.

``Stage`` is one stage's status ("ok", "failed", "skipped"), reason and outcome
token; ``outcome_metrics`` turns the stages and the config's ``expect`` section into
``run/status``, ``run/failed_stages``, ``run/expected`` and ``run/reason``;
``verdict`` is the summary line. Used by experiments.pipeline, experiments.recording
and experiments.cli; it imports none of them, so that the recording does not import
the pipeline that writes it (no import cycle in experiments/).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

Metrics = dict[str, Any]


@dataclass(frozen=True)
class Stage:
    """Outcome of one stage: status "ok" | "failed" | "skipped", and why.

    ``outcome`` is the token of a failure that a config's ``expect`` section can
    name (an IPOPT status, "fell", "unstable", ...; experiments.config.ExpectSection);
    "exception" (a stage that raised) can never be expected.
    """

    status: str
    reason: str = ""
    outcome: str = ""

    @property
    def failed(self) -> bool:
        return self.status == "failed"


def failed_stage(outcome: str, reason: str) -> Stage:
    """A failed stage; ``outcome`` is the token ``expect`` names, ``reason`` the text."""
    return Stage("failed", reason, outcome)


def outcome_metrics(stages: dict[str, Stage], expected: dict[str, str]) -> Metrics:
    """The run's verdict from its stages and the config's expected failures.

    Args:
        stages: stage name (passive, simulation, optimizer, validation, mujoco/<mode>,
            sweep) -> Stage, of the stages that ran or were skipped.
        expected: stage name -> expected outcome token (ExpectSection.entries()).

    Returns:
        ``run/status`` ("ok" or "failed"); ``run/failed_stages``, the comma-separated
        names of the stages that failed unexpectedly or did not fail as expected
        ("" when none); ``run/expected``, the expected failures that happened
        ("optimizer Invalid_Step", comma-separated, "" when none); ``run/reason``,
        the line printed after the status ("optimizer (Invalid_Step: ...), ...").
    """
    failures: list[tuple[str, str]] = []
    met: list[str] = []
    for name, stage in stages.items():
        want = expected.get(name)
        if stage.failed:
            if want is not None and stage.outcome != "exception" and want in ("failed", stage.outcome):
                met.append(f"{name} {stage.outcome}")
            else:
                why = stage.reason
                if stage.outcome not in ("", "exception") and not why.startswith(stage.outcome):
                    why = f"{stage.outcome}: {why}"  # the token an expect entry would name
                if want is not None:
                    why += f"; expected {want}"
                failures.append((name, why))
        elif want is not None:
            how = "succeeded" if stage.status == "ok" else f"was skipped: {stage.reason}"
            failures.append((name, f"expected {want}, but the stage {how}"))
    for name, want in expected.items():
        if name not in stages:
            failures.append((name, f"expected {want}, but the stage is not enabled"))
    m: Metrics = {
        "run/status": "failed" if failures else "ok",
        "run/failed_stages": ",".join(name for name, _ in failures),
        "run/expected": ", ".join(met),
    }
    if failures:
        m["run/reason"] = ", ".join(f"{name} ({why})" for name, why in failures)
    return m


def verdict(metrics: Metrics) -> str:
    """The first word(s) of a run's summary line: "ok", "ok (expected: optimizer
    Invalid_Step)", or "failed: optimizer (Invalid_Step: ...), mujoco/open_loop (...)"."""
    status = str(metrics.get("run/status"))
    if status == "ok":
        expected = metrics.get("run/expected")
        return f"ok (expected: {expected})" if expected else "ok"
    reason = metrics.get("run/reason")
    return f"{status}: {reason}" if reason else status
