"""Any OpenAI-compatible chat-completions server (OpenAI, vLLM, Ollama, llama.cpp server).

Retries are ours, not the client's, so the bound and the backoff are explicit and logged; only
failures a retry can fix are retried (5xx, 429, connection errors, timeouts). The key comes from an
environment variable named in the config and is never logged or stored.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass

from ..base import BackendUnavailable, PlanRequest

log = logging.getLogger(__name__)


@dataclass
class OpenAIConfig:
    base_url: str | None = None
    """None: the client's default (OPENAI_BASE_URL, else api.openai.com)."""
    model: str = "gpt-4"
    api_key_env: str = "OPENAI_API_KEY"
    timeout_s: float = 60.0
    max_retries: int = 3
    backoff_s: float = 1.0
    temperature: float = 0.0
    max_tokens: int = 256


def is_configured(cfg: OpenAIConfig) -> bool:
    """Whether the user pointed us at an endpoint (so the default chain should try it)."""
    return bool(cfg.base_url or os.environ.get("OPENAI_BASE_URL")
                or os.environ.get(cfg.api_key_env))


class OpenAIBackend:
    name = "openai"
    cacheable = True

    def __init__(self, cfg: OpenAIConfig):
        try:
            import openai
        except ImportError as e:
            raise BackendUnavailable(f"the `openai` package is not installed: {e}") from e
        self._openai = openai
        self.cfg = cfg
        self.model = cfg.model
        # Local servers (Ollama, llama.cpp) ignore the key, but the client insists on one.
        key = os.environ.get(cfg.api_key_env) or "not-needed"
        self._client = openai.OpenAI(base_url=cfg.base_url, api_key=key, timeout=cfg.timeout_s,
                                     max_retries=0)

    @property
    def endpoint(self) -> str:
        return str(self._client.base_url)

    def cache_extra(self, request: PlanRequest) -> str:
        return f"temperature={self.cfg.temperature}"

    def complete(self, request: PlanRequest) -> str:
        errors = self._openai
        retryable = (errors.APIConnectionError, errors.InternalServerError, errors.RateLimitError)
        attempts = self.cfg.max_retries + 1
        for attempt in range(attempts):
            try:
                reply = self._client.chat.completions.create(
                    model=self.cfg.model,
                    messages=[{"role": "user", "content": request.prompt}],
                    temperature=self.cfg.temperature,
                    max_tokens=self.cfg.max_tokens,
                )
            except retryable as e:
                if attempt + 1 == attempts:
                    raise BackendUnavailable(
                        f"{self.endpoint} ({self.cfg.model}) failed {attempts} times; last: "
                        f"{type(e).__name__}: {e}") from e
                wait = self.cfg.backoff_s * 2**attempt
                log.warning("planner endpoint %s: %s; retry %d/%d in %.1f s", self.endpoint,
                            type(e).__name__, attempt + 1, self.cfg.max_retries, wait)
                time.sleep(wait)
            except errors.APIStatusError as e:
                raise BackendUnavailable(
                    f"{self.endpoint} ({self.cfg.model}) refused the request: "
                    f"HTTP {e.status_code}: {e.message}") from e
            else:
                if not reply.choices:
                    raise BackendUnavailable(f"{self.endpoint} returned no choices")
                return reply.choices[0].message.content or ""
        raise AssertionError("unreachable")
