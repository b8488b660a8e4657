"""Collecting `Problem`s while reading, without flooding: a long damaged log must not give a million lines.

Each topic keeps its first `per_topic` warnings; later ones are only counted and summarised by
`finish()` ("... and 812 more warnings on /tof/points"). Identical messages are recorded once.
"""

from __future__ import annotations

from voodoo_cli.ingest.types import Problem

__all__ = ["ProblemSink"]


class ProblemSink:
    """Appends `Problem`s for one file to `problems` (a list shared with the reader)."""

    def __init__(self, path: str, problems: list[Problem] | None = None, *, per_topic: int = 5) -> None:
        self.path = path
        self.problems: list[Problem] = [] if problems is None else problems
        self._per_topic = per_topic
        self._counts: dict[str, int] = {}
        self._seen = {(p.message, p.severity) for p in self.problems}

    def _add(self, message: str, severity: str) -> None:
        if (message, severity) in self._seen:
            return
        self._seen.add((message, severity))
        self.problems.append(Problem(self.path, message, severity))

    def warn(self, topic: str, message: str) -> None:
        """Data skipped. `topic` groups the warnings for the per-topic cap ("" for file-level)."""
        count = self._counts.get(topic, 0) + 1
        self._counts[topic] = count
        if count <= self._per_topic:
            self._add(message, "warning")

    def error(self, message: str) -> None:
        """Reading stopped early, or nothing usable."""
        self._add(message, "error")

    @property
    def has_error(self) -> bool:
        return any(p.severity == "error" for p in self.problems)

    def finish(self) -> None:
        """Summarise the warnings that were only counted."""
        for topic, count in self._counts.items():
            extra = count - self._per_topic
            if extra > 0:
                where = f" on {topic}" if topic else ""
                self._add(f"... and {extra} more warnings{where} (messages skipped)", "warning")
        self._counts = {}
