"""What a fuzz campaign records as it goes: every finished run in DIR/fuzz.runs.jsonl
(`RunJournal`, so that an interrupted campaign resumes), keyed by the code that ran it
(`code_version`).
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any


class RunJournal:
    """DIR/fuzz.runs.jsonl: every finished run as it arrives, keyed by its scene file's
    sha256 and the supervisor, so that a campaign that was interrupted (a killed process, a
    lost Ray cluster) restarts where it stopped. Only runs of the same code (the same
    invqp/ folder, `code_version`) and the same duration are reused."""

    def __init__(self, path: Path, options: Mapping[str, Any]) -> None:
        self.key = json.dumps(
            {k: options.get(k) for k in ("tree", "diff", "duration")}, sort_keys=True
        )
        self.known: dict[tuple[str, str], dict[str, Any]] = {}
        if path.is_file():
            for line in path.read_text(encoding="utf-8").splitlines():
                try:
                    entry = json.loads(line)
                except json.JSONDecodeError:  # a line cut by the interruption
                    continue
                if entry.get("code") == self.key:
                    self.known[(entry["scene_sha256"], entry["supervisor"])] = entry["metrics"]
        self.file = path.open("a", encoding="utf-8")

    def get(self, digest: str, kind: str) -> dict[str, Any] | None:
        return self.known.get((digest, kind))

    def add(self, digest: str, kind: str, metrics: Mapping[str, Any]) -> None:
        entry = {"scene_sha256": digest, "supervisor": kind, "code": self.key, "metrics": metrics}
        self.file.write(json.dumps(entry, separators=(",", ":")) + "\n")
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def code_version() -> dict[str, Any]:
    """{"commit": the git commit of the invqp source, "tree": the hash of its invqp/ folder
    there, "modified": the files changed under invqp/ since, "diff": the sha256 of those
    changes} (empty when it is not a git checkout)."""
    root = Path(__file__).resolve().parents[4]

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(root), *args],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout

    try:
        commit, tree = git("rev-parse", "HEAD", "HEAD:invqp").split()
        status = git("status", "--porcelain", "--untracked-files=no", "--", "invqp")
        diff = git("diff", "HEAD", "--", "invqp")
    except (OSError, ValueError, subprocess.SubprocessError):
        return {}
    return {
        "commit": commit,
        "tree": tree,
        "modified": [ln[3:] for ln in status.splitlines()],
        "diff": hashlib.sha256(diff.encode()).hexdigest(),
    }


__all__ = [
    "RunJournal",
    "code_version",
]
