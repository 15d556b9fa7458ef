"""One planner over several backends: prompt → (cache | backend) → parse → filter → Plan."""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import field
from typing import Any, Protocol

from psl_ms.settings import defaults_from

from .backends.local_llm import LocalConfig
from .backends.openai_api import OpenAIConfig, is_configured
from .base import BackendUnavailable, EmptyPlanError, Plan, PlanError, PlanRequest
from .cache import PlanCache
from .parser import filter_steps, parse_reply
from .prompt import build_prompt

log = logging.getLogger(__name__)

BACKENDS = ("auto", "openai", "local", "paper")


class Backend(Protocol):
    name: str
    model: str
    cacheable: bool
    # optional: `endpoint: str`, the server that answers (part of the cache key); see _endpoint

    def cache_extra(self, request: PlanRequest) -> str: ...

    def complete(self, request: PlanRequest) -> str: ...


@defaults_from("planner/default.yaml", "cache")
class CacheConfig:
    enabled: bool
    dir: str


@defaults_from("planner/default.yaml")
class PlannerConfig:
    backend: str
    """auto: cache → the configured OpenAI-compatible endpoint (if any) → local."""
    conditions: list[str]
    cache: CacheConfig = field(default_factory=CacheConfig)
    openai: OpenAIConfig = field(default_factory=OpenAIConfig)
    local: LocalConfig = field(default_factory=LocalConfig)


def _build(name: str, cfg: PlannerConfig) -> Backend:
    if name == "openai":
        from .backends.openai_api import OpenAIBackend

        return OpenAIBackend(cfg.openai)
    if name == "local":
        from .backends.local_llm import LocalBackend

        return LocalBackend(cfg.local)
    if name == "paper":
        from .backends.paper import PaperBackend

        return PaperBackend()
    raise ValueError(f"unknown planner backend {name!r}; choose one of {', '.join(BACKENDS)}")


def _endpoint(backend: Backend) -> str:
    """Where a backend's replies come from: a server's base URL, "" for an embedded model."""
    return str(getattr(backend, "endpoint", "") or "")


class Planner:
    """Plans a task description over a scene's labels, trying backends in order."""

    def __init__(self, cfg: PlannerConfig, backends: Sequence[Backend] | None = None):
        self.cfg = cfg
        self.conditions = tuple(cfg.conditions)
        self.cache = PlanCache(cfg.cache.dir) if cfg.cache.enabled else None
        self._backends = list(backends) if backends is not None else None

    @property
    def chain(self) -> list[str]:
        if self.cfg.backend == "auto":
            return (["openai"] if is_configured(self.cfg.openai) else []) + ["local"]
        return [self.cfg.backend]

    def backends(self) -> list[Backend]:
        """The chain's backends, built lazily (the local model loads on first use only)."""
        if self._backends is None:
            built, why = [], []
            for name in self.chain:
                try:
                    built.append(_build(name, self.cfg))
                except BackendUnavailable as e:
                    log.warning("planner backend %s unavailable: %s", name, e)
                    why.append(f"{name}: {e}")
            if not built:
                raise BackendUnavailable("no planner backend available; " + "; ".join(why))
            self._backends = built
        return self._backends

    def plan(self, description: str, labels: Sequence[str], task: str | None = None) -> Plan:
        t0 = time.perf_counter()
        prompt = build_prompt(description, self.conditions)
        request = PlanRequest(prompt, description, tuple(labels), self.conditions, task)
        backends = self.backends()
        keyed = [(b, self._key(b, request)) for b in backends]
        for backend, key in keyed:  # any cached reply beats any call
            entry = self.cache.get(key) if key else None
            if entry is None:
                continue
            try:
                return self._finish(backend, request, entry["raw"], t0, cached=True)
            except EmptyPlanError as e:
                log.warning("ignoring cached reply of %s: %s", backend.name, e)
        failure: PlanError | None = None
        for backend, key in keyed:
            try:
                t_call = time.perf_counter()
                raw = backend.complete(request)
                seconds = time.perf_counter() - t_call
                plan = self._finish(backend, request, raw, t0, cached=False)
            except PlanError as e:
                log.warning("planner backend %s failed: %s", backend.name, e)
                failure = e
                continue
            if key:  # only replies that gave a plan: a flaky endpoint gets another chance
                self.cache.put(key, backend=backend.name, model=backend.model, prompt=prompt,
                               raw=raw, seconds=seconds, extra=backend.cache_extra(request),
                               endpoint=_endpoint(backend))
            return plan
        assert failure is not None
        raise failure

    def _key(self, backend: Backend, request: PlanRequest) -> str | None:
        if self.cache is None or not backend.cacheable:
            return None
        return PlanCache.key(backend.name, backend.model, request.prompt,
                             backend.cache_extra(request), endpoint=_endpoint(backend))

    def _finish(self, backend: Backend, request: PlanRequest, raw: str, t0: float,
                cached: bool) -> Plan:
        steps, dropped = filter_steps(parse_reply(raw), request.labels, request.conditions)
        if not steps:
            raise EmptyPlanError(raw, dropped, backend.name)
        return Plan(steps=steps, raw=raw, prompt=request.prompt, dropped=dropped,
                    backend=backend.name, model=backend.model,
                    seconds=time.perf_counter() - t0, cached=cached)


def planner_config(cfg: Mapping[str, Any] | Any | None = None) -> PlannerConfig:
    """A typed config from a DictConfig, a plain dict or None (defaults); unknown keys fail."""
    from omegaconf import OmegaConf

    schema = OmegaConf.structured(PlannerConfig)
    if cfg is None:
        return OmegaConf.to_object(schema)
    if not OmegaConf.is_config(cfg):
        cfg = OmegaConf.create(dict(cfg))
    return OmegaConf.to_object(OmegaConf.merge(schema, cfg))


def make_planner(cfg: Mapping[str, Any] | Any | None = None) -> Planner:
    """The planner for `cfg.planner` (Hydra group `planner`), or defaults when cfg is None."""
    pc = planner_config(cfg)
    if pc.backend not in BACKENDS:
        raise ValueError(f"unknown planner backend {pc.backend!r}; "
                         f"choose one of {', '.join(BACKENDS)}")
    return Planner(pc)
