"""Replies on disk keyed by (backend, endpoint, model, prompt): a re-run with the same key makes
no call. The endpoint is the server's URL for a remote backend ("" for local ones): two servers
may serve different weights under one model name.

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
KEY_VERSION = 2
"""Bumped when what a key covers changes (2: the endpoint); older entries are never read."""


class PlanCache:
    def __init__(self, directory: str | os.PathLike = DEFAULT_DIR):
        self.dir = Path(os.path.expandvars(str(directory))).expanduser()

    @staticmethod
    def key(backend: str, model: str, prompt: str, extra: str = "", endpoint: str = "") -> str:
        """`extra` carries what else shapes the reply (a constrained decoder's vocabulary);
        `endpoint` the server that answered (its base URL; "" for an embedded model)."""
        blob = json.dumps([KEY_VERSION, backend, endpoint, model, prompt, extra],
                          ensure_ascii=False)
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
            seconds: float, extra: str = "", endpoint: str = "") -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        entry = {"version": KEY_VERSION, "backend": backend, "endpoint": endpoint,
                 "model": model, "prompt": prompt, "extra": extra, "raw": raw,
                 "seconds": seconds, "created": time.time()}
        fd, tmp = tempfile.mkstemp(dir=self.dir, suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump(entry, f, ensure_ascii=False, indent=1)
            os.replace(tmp, self._path(key))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
