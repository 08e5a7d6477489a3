"""Reusing finished stages: SCENE/colmap/stages.json records, per stage, the fingerprint of everything it
depended on (photos, settings, the previous stage's fingerprint) and its small result. A rerun skips a
stage whose fingerprint is unchanged; a changed one runs again, and so does every stage after it.

stages.json is also how ``radiance poses`` knows SCENE is its own: it is written (empty) before anything
else goes into SCENE (see ``scene_folder.claim``).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from radiance.files import write_text

STAGES_FILE = "stages.json"


def fingerprint(*parts) -> str:
    """A hex digest of ``parts`` (anything JSON can write, else its str)."""
    return hashlib.sha1(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


class StageCache:
    """work/stages.json: {stage: {"key": fingerprint, "result": dict}}, rewritten atomically."""

    def __init__(self, work: Path):
        self.path = work / STAGES_FILE
        try:
            self.done = json.loads(self.path.read_text()) if self.path.is_file() else {}
        except (ValueError, OSError):
            self.done = {}  # unreadable bookkeeping: every stage simply runs again
        if not isinstance(self.done, dict):
            self.done = {}

    def finished(self, stage: str, key: str) -> dict | None:
        """The result ``stage`` recorded under ``key``, or None when it must run."""
        entry = self.done.get(stage)
        return entry["result"] if isinstance(entry, dict) and entry.get("key") == key else None

    def forget(self, *stages: str) -> None:
        """Drop the records of ``stages`` before their outputs are replaced, so a failure part-way leaves
        no record of outputs that are gone."""
        if any(s in self.done for s in stages):
            for s in stages:
                self.done.pop(s, None)
            write_text(self.path, json.dumps(self.done, indent=1))

    def mark(self, stage: str, key: str, result: dict) -> None:
        """Record that ``stage`` finished under ``key`` with ``result``."""
        self.done[stage] = {"key": key, "result": result}
        write_text(self.path, json.dumps(self.done, indent=1))
