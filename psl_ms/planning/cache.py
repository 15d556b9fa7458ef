"""Replies on disk keyed by (backend, model, prompt): a re-run with the same key makes no call.

Raw replies are stored, not parsed plans, so a better parser or filter applies to old replies.
One small JSON file per key; writes go through a temporary file so readers never see half a file.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from pathlib import Path

DEFAULT_DIR = "~/.cache/psl_ms/plans"


class PlanCache:
    def __init__(self, directory: str | os.PathLike = DEFAULT_DIR):
        self.dir = Path(os.path.expandvars(str(directory))).expanduser()

    @staticmethod
    def key(backend: str, model: str, prompt: str, extra: str = "") -> str:
        """`extra` carries what else shapes the reply (a constrained decoder's vocabulary)."""
        blob = json.dumps([backend, model, prompt, extra], ensure_ascii=False)
        return hashlib.sha256(blob.encode()).hexdigest()

    def _path(self, key: str) -> Path:
        return self.dir / f"{key}.json"

    def get(self, key: str) -> dict | None:
        try:
            with open(self._path(key), encoding="utf-8") as f:
                entry = json.load(f)
        except (OSError, ValueError):
            return None
        return entry if isinstance(entry, dict) and isinstance(entry.get("raw"), str) else None

    def put(self, key: str, *, backend: str, model: str, prompt: str, raw: str,
            seconds: float, extra: str = "") -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        entry = {"backend": backend, "model": model, "prompt": prompt, "extra": extra,
                 "raw": raw, "seconds": seconds, "created": time.time()}
        fd, tmp = tempfile.mkstemp(dir=self.dir, suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump(entry, f, ensure_ascii=False, indent=1)
            os.replace(tmp, self._path(key))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
