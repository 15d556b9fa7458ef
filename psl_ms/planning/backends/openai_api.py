"""Any OpenAI-compatible chat-completions server (OpenAI, vLLM, Ollama, llama.cpp server).

Retries are ours, not the client's, so the bound and the backoff are explicit and logged; only
failures a retry can fix are retried (5xx, 429, connection errors, timeouts). All tries together,
backoff included, end within `deadline_s` (55 s by default): each try's timeout is cut to the
time left, so a hung endpoint gives its error, or hands over to the next backend of the chain,
within a minute. The key comes from an environment variable named in the config and is never
logged or stored.
"""

from __future__ import annotations

import logging
import os
import time

from psl_ms.settings import defaults_from

from ..base import BackendUnavailable, PlanRequest

log = logging.getLogger(__name__)


@defaults_from("planner/default.yaml", "openai")
class OpenAIConfig:
    base_url: str | None
    """None: the client's default (OPENAI_BASE_URL, else api.openai.com)."""
    model: str
    api_key_env: str
    timeout_s: float
    """One try's limit on connecting and on each read (the httpx timeout), cut to the time
    left of `deadline_s`. As long as the deadline: a slow server (a CPU-bound Ollama) may use
    it all for one reply; a hung one is not tried again."""
    max_retries: int
    backoff_s: float
    deadline_s: float
    """All tries and the waits between them end within this many seconds: a hung endpoint
    fails after one 55 s try; refusals and 5xx are retried (1 + 2 + 4 s backoff) inside it."""
    temperature: float
    max_tokens: int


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
        """The server's base URL as the client resolved it (config, else $OPENAI_BASE_URL,
        else api.openai.com), without a trailing slash: part of the cache key."""
        return str(self._client.base_url).rstrip("/")

    def cache_extra(self, request: PlanRequest) -> str:
        return f"temperature={self.cfg.temperature}"

    def complete(self, request: PlanRequest) -> str:
        errors = self._openai
        retryable = (errors.APIConnectionError, errors.InternalServerError, errors.RateLimitError)
        attempts = self.cfg.max_retries + 1
        start = time.monotonic()
        for attempt in range(attempts):
            left = self.cfg.deadline_s - (time.monotonic() - start)
            try:
                reply = self._client.chat.completions.create(
                    model=self.cfg.model,
                    messages=[{"role": "user", "content": request.prompt}],
                    temperature=self.cfg.temperature,
                    max_tokens=self.cfg.max_tokens,
                    timeout=max(0.01, min(self.cfg.timeout_s, left)),
                )
            except retryable as e:
                spent = time.monotonic() - start
                wait = self.cfg.backoff_s * 2**attempt
                last = f"{type(e).__name__}: {e}"
                if attempt + 1 == attempts:
                    raise BackendUnavailable(
                        f"{self.endpoint} ({self.cfg.model}) failed {attempts} times in "
                        f"{spent:.1f} s; last: {last}") from e
                if spent + wait + 0.05 >= self.cfg.deadline_s:
                    raise BackendUnavailable(
                        f"{self.endpoint} ({self.cfg.model}) gave no reply within the "
                        f"{self.cfg.deadline_s:g} s deadline (planner.openai.deadline_s; "
                        f"{attempt + 1} tries); last: {last}") from e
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
