"""DrQ-v2 (Yarats et al., 2021), in one file like the reference implementation.

The networks, losses, noise and update order follow the reference, so the same weights, batch
and seed give the same losses (``scripts/bench_agent.py`` checks this). What differs is how
the work is done, for a CPU:
- the random shift is an integer crop of uint8 frames, not ``grid_sample`` on floats;
- the convs run channels-last (oneDNN's native layout) with in-place ReLUs, and the /255 - 0.5
  scaling casts the frames on the way;
- the actor update reads the critic through detached weights (its loss needs dQ/da only, the
  reference computes the critic's gradients there and drops them);
- the target critic moves with one fused lerp;
- on the CPU, glibc keeps freed memory (``reuse_freed_memory``) so that the update's large
  activations do not fault in fresh pages each time.
``torch.compile`` was tried and made the update slower on CPU, so it is not used.

``encoder="mlp"`` swaps the conv stack for a small MLP over flat state vectors; actor, critic
and update stay the same.
"""

from __future__ import annotations

import ctypes
import re
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from torch import distributions as pyd
from torch.func import functional_call


def schedule(spec: str | float, step: int) -> float:
    """Value of a schedule at ``step``: a constant, ``linear(init, final, duration)`` or
    ``step_linear(init, final1, duration1, final2, duration2)``, as in the reference."""
    try:
        return float(spec)
    except ValueError:
        pass
    match = re.fullmatch(r"\s*(linear|step_linear)\((.*)\)\s*", str(spec))
    if match is None:
        raise ValueError(f"unknown schedule {spec!r}")
    kind, args = match.group(1), [float(a) for a in match.group(2).split(",")]
    if kind == "linear" and len(args) == 3:
        init, final, duration = args
        mix = float(np.clip(step / duration, 0.0, 1.0))
        return (1.0 - mix) * init + mix * final
    if kind == "step_linear" and len(args) == 5:
        init, final1, duration1, final2, duration2 = args
        if step <= duration1:
            mix = float(np.clip(step / duration1, 0.0, 1.0))
            return (1.0 - mix) * init + mix * final1
        mix = float(np.clip((step - duration1) / duration2, 0.0, 1.0))
        return (1.0 - mix) * final1 + mix * final2
    raise ValueError(f"wrong number of arguments in schedule {spec!r}")


def weight_init(module: nn.Module) -> None:
    """Orthogonal weights, zero biases (ReLU gain for convs), as in the reference."""
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight.data)
        if module.bias is not None:
            module.bias.data.fill_(0.0)
    elif isinstance(module, nn.Conv2d | nn.ConvTranspose2d):
        nn.init.orthogonal_(module.weight.data, nn.init.calculate_gain("relu"))
        if module.bias is not None:
            module.bias.data.fill_(0.0)


def soft_update(net: nn.Module, target: nn.Module, tau: float) -> None:
    """Polyak average ``target <- (1 - tau) target + tau net`` in one fused call."""
    with torch.no_grad():
        torch._foreach_lerp_(list(target.parameters()), list(net.parameters()), tau)


class TruncatedNormal(pyd.Normal):
    """Normal whose samples are clamped into (low, high) with a straight-through gradient."""

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor, low: float = -1.0,
                 high: float = 1.0, eps: float = 1e-6):
        super().__init__(loc, scale, validate_args=False)
        self.low, self.high, self.eps = low, high, eps

    def _clamp(self, x: torch.Tensor) -> torch.Tensor:
        clamped = torch.clamp(x, self.low + self.eps, self.high - self.eps)
        return x - x.detach() + clamped.detach()

    def sample(self, clip: float | None = None, sample_shape: Sequence[int] = ()
               ) -> torch.Tensor:
        shape = self._extended_shape(torch.Size(sample_shape))
        noise = torch.randn(shape, dtype=self.loc.dtype, device=self.loc.device) * self.scale
        if clip is not None:
            noise = torch.clamp(noise, -clip, clip)
        return self._clamp(self.loc + noise)


class RandomShiftsAug(nn.Module):
    """Shift each image by up to ``pad`` pixels with replicated borders.

    Equal to the reference's replicate-pad + ``grid_sample`` (whose sample points land on pixel
    centres), done as an integer crop: clamping indices is replicate padding. Works on uint8,
    draws its shifts like the reference, and returns a channels-last view.
    """

    def __init__(self, pad: int = 4):
        super().__init__()
        self.pad = pad

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, _, h, w = x.shape
        # Drawn as floats, as the reference does, so that one seed gives the same shifts.
        shift = torch.randint(0, 2 * self.pad + 1, (n, 1, 1, 2), device=x.device,
                              dtype=torch.float32).long().view(n, 2)
        rows = (torch.arange(h, device=x.device) + shift[:, 1:] - self.pad).clamp_(0, h - 1)
        cols = (torch.arange(w, device=x.device) + shift[:, :1] - self.pad).clamp_(0, w - 1)
        batch = torch.arange(n, device=x.device)[:, None, None]
        out = x.permute(0, 2, 3, 1)[batch, rows[:, :, None], cols[:, None, :]]
        return out.permute(0, 3, 1, 2)


class Encoder(nn.Module):
    """Four 3x3 convs (32 channels, the first with stride 2) over frames in [0, 255]."""

    def __init__(self, obs_shape: Sequence[int], channels_last: bool = True):
        super().__init__()
        if len(obs_shape) != 3:
            raise ValueError(f"the conv encoder wants (C, H, W) frames, got {tuple(obs_shape)}")
        channels, height, width = obs_shape
        # The last ReLU is applied in forward, after the switch back to the standard layout.
        self.convnet = nn.Sequential(
            nn.Conv2d(channels, 32, 3, stride=2), nn.ReLU(inplace=True),
            nn.Conv2d(32, 32, 3, stride=1), nn.ReLU(inplace=True),
            nn.Conv2d(32, 32, 3, stride=1), nn.ReLU(inplace=True),
            nn.Conv2d(32, 32, 3, stride=1),
        )
        out_h, out_w = (height - 3) // 2 + 1 - 6, (width - 3) // 2 + 1 - 6
        self.repr_dim = 32 * out_h * out_w
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        self.apply(weight_init)
        self.to(memory_format=self.memory_format)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        # obs / 255 - 0.5 as in the reference; dividing a uint8 tensor casts it on the way.
        x = torch.div(obs.contiguous(memory_format=self.memory_format), 255.0).sub_(0.5)
        # Flattening wants the standard layout; switching before the ReLU keeps its backward on
        # one layout (mixed layouts take a slow path).
        h = self.convnet(x).contiguous()
        return torch.relu_(h).flatten(1)


class StateEncoder(nn.Module):
    """Two-layer MLP over flat state vectors; trained by the critic like the conv encoder."""

    def __init__(self, obs_shape: Sequence[int], hidden_dim: int = 256):
        super().__init__()
        if len(obs_shape) != 1:
            raise ValueError(f"the MLP encoder wants flat states, got {tuple(obs_shape)}")
        self.net = nn.Sequential(
            nn.Linear(obs_shape[0], hidden_dim), nn.ReLU(inplace=True),
            nn.Linear(hidden_dim, hidden_dim), nn.ReLU(inplace=True),
        )
        self.repr_dim = hidden_dim
        self.apply(weight_init)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs.float())


class Actor(nn.Module):
    """Trunk (Linear -> LayerNorm -> Tanh), then an MLP to a tanh mean with scheduled std."""

    def __init__(self, repr_dim: int, action_shape: Sequence[int], feature_dim: int,
                 hidden_dim: int):
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(repr_dim, feature_dim),
                                   nn.LayerNorm(feature_dim), nn.Tanh())
        self.policy = nn.Sequential(
            nn.Linear(feature_dim, hidden_dim), nn.ReLU(inplace=True),
            nn.Linear(hidden_dim, hidden_dim), nn.ReLU(inplace=True),
            nn.Linear(hidden_dim, action_shape[0]),
        )
        self.apply(weight_init)

    def forward(self, obs: torch.Tensor, std: float) -> TruncatedNormal:
        mu = torch.tanh(self.policy(self.trunk(obs)))
        return TruncatedNormal(mu, torch.ones_like(mu) * std)


class Critic(nn.Module):
    """Twin Q heads over a shared trunk. ``layernorm`` puts a LayerNorm after each hidden layer
    of the heads (RLPD, Ball et al. 2023): the Q a head can extrapolate to is then bounded by its
    last layer's weights, which keeps a critic that rarely sees reward from climbing on its own
    bootstraps. Off, the critic is DrQ-v2's."""

    def __init__(self, repr_dim: int, action_shape: Sequence[int], feature_dim: int,
                 hidden_dim: int, layernorm: bool = False):
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(repr_dim, feature_dim),
                                   nn.LayerNorm(feature_dim), nn.Tanh())

        def hidden(width_in: int) -> list[nn.Module]:
            norm = [nn.LayerNorm(hidden_dim)] if layernorm else []
            return [nn.Linear(width_in, hidden_dim), *norm, nn.ReLU(inplace=True)]

        def q_head() -> nn.Sequential:
            return nn.Sequential(*hidden(feature_dim + action_shape[0]), *hidden(hidden_dim),
                                 nn.Linear(hidden_dim, 1))

        self.Q1, self.Q2 = q_head(), q_head()
        self.apply(weight_init)

    def forward(self, obs: torch.Tensor, action: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        h_action = torch.cat([self.trunk(obs), action], dim=-1)
        return self.Q1(h_action), self.Q2(h_action)


class DrQV2Agent:
    """DrQ-v2 on shapes only: ``obs_shape`` (C, H, W) frames or (D,) states, ``action_shape``
    (A,) in [-1, 1]. ``act`` takes one observation or a batch (numpy or torch); ``update`` takes
    a replay buffer (anything with ``sample(n)``), an iterator of batches, or one batch
    ``(obs, action, reward, discount, next_obs)``."""

    def __init__(self, obs_shape: Sequence[int], action_shape: Sequence[int],
                 device: str | torch.device = "cpu", lr: float = 1e-4, feature_dim: int = 50,
                 hidden_dim: int = 1024, critic_target_tau: float = 0.01,
                 num_expl_steps: int = 2000, update_every_steps: int = 2,
                 stddev_schedule: str | float = "linear(1.0,0.1,500000)",
                 stddev_clip: float = 0.3, batch_size: int = 256, encoder: str = "conv",
                 aug_pad: int = 4, state_hidden_dim: int = 256, channels_last: bool = True,
                 reuse_cpu_memory: bool = True, critic_layernorm: bool = False):
        self.obs_shape, self.action_shape = tuple(obs_shape), tuple(action_shape)
        self.device = torch.device(resolve_device(device))
        self.critic_target_tau = critic_target_tau
        self.update_every_steps = update_every_steps
        self.num_expl_steps = num_expl_steps
        self.stddev_schedule = stddev_schedule
        self.stddev_clip = stddev_clip
        self.batch_size = batch_size
        if reuse_cpu_memory and self.device.type == "cpu":
            reuse_freed_memory()

        if encoder == "conv":
            self.encoder: nn.Module = Encoder(obs_shape, channels_last).to(self.device)
            self.aug: nn.Module = RandomShiftsAug(aug_pad) if aug_pad > 0 else nn.Identity()
        elif encoder == "mlp":
            self.encoder = StateEncoder(obs_shape, state_hidden_dim).to(self.device)
            self.aug = nn.Identity()
        else:
            raise ValueError(f"encoder must be 'conv' or 'mlp', got {encoder!r}")
        repr_dim = self.encoder.repr_dim
        self.actor = Actor(repr_dim, action_shape, feature_dim, hidden_dim).to(self.device)
        self.critic = Critic(repr_dim, action_shape, feature_dim, hidden_dim,
                             critic_layernorm).to(self.device)
        self.critic_target = Critic(repr_dim, action_shape, feature_dim, hidden_dim,
                                    critic_layernorm).to(self.device)
        self.critic_target.load_state_dict(self.critic.state_dict())

        self.encoder_opt = torch.optim.Adam(self.encoder.parameters(), lr=lr)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=lr)
        self.train()
        self.critic_target.train()

    def train(self, training: bool = True) -> None:
        self.training = training
        for module in (self.encoder, self.actor, self.critic):
            module.train(training)

    @torch.no_grad()
    def act(self, obs: Any, step: int, eval_mode: bool) -> Any:
        """Action(s) for one observation or a batch: the mean in eval mode, else a sample with
        the scheduled std (uniform for the first ``num_expl_steps`` steps). Returns numpy for
        numpy input, else a tensor on the agent's device."""
        as_numpy = not isinstance(obs, torch.Tensor)
        obs = torch.as_tensor(obs, device=self.device)
        single = obs.dim() == len(self.obs_shape)
        if single:
            obs = obs.unsqueeze(0)
        dist = self.actor(self.encoder(obs), schedule(self.stddev_schedule, step))
        if eval_mode:
            action = dist.mean
        else:
            action = dist.sample(clip=None)
            if step < self.num_expl_steps:
                action.uniform_(-1.0, 1.0)
        if single:
            action = action[0]
        return action.cpu().numpy() if as_numpy else action

    def update(self, replay: Any, step: int) -> dict[str, float]:
        """One DrQ-v2 update every ``update_every_steps`` steps: critic (and encoder) on the
        n-step target, actor on detached features, then the target critic."""
        if step % self.update_every_steps != 0:
            return {}
        obs, action, reward, discount, next_obs = self._batch(replay)

        obs = self.encoder(self.aug(obs))
        with torch.no_grad():
            next_obs = self.encoder(self.aug(next_obs))

        metrics = {"batch_reward": reward.mean().item()}
        metrics.update(self.update_critic(obs, action, reward, discount, next_obs, step))
        metrics.update(self.update_actor(obs.detach(), step))
        soft_update(self.critic, self.critic_target, self.critic_target_tau)
        return metrics

    def update_critic(self, obs: torch.Tensor, action: torch.Tensor, reward: torch.Tensor,
                      discount: torch.Tensor, next_obs: torch.Tensor, step: int
                      ) -> dict[str, float]:
        with torch.no_grad():
            dist = self.actor(next_obs, schedule(self.stddev_schedule, step))
            next_action = dist.sample(clip=self.stddev_clip)
            target_q1, target_q2 = self.critic_target(next_obs, next_action)
            target_q = reward + discount * torch.min(target_q1, target_q2)

        q1, q2 = self.critic(obs, action)
        critic_loss = F.mse_loss(q1, target_q) + F.mse_loss(q2, target_q)

        self.encoder_opt.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        self.encoder_opt.step()
        return {"critic_target_q": target_q.mean().item(), "critic_q1": q1.mean().item(),
                "critic_q2": q2.mean().item(), "critic_loss": critic_loss.item()}

    def update_actor(self, obs: torch.Tensor, step: int) -> dict[str, float]:
        stddev = schedule(self.stddev_schedule, step)
        dist = self.actor(obs, stddev)
        action = dist.sample(clip=self.stddev_clip)
        log_prob = dist.log_prob(action).sum(-1, keepdim=True)
        # Detached critic weights: autograd then skips the critic's own gradients, which the
        # reference computes and throws away.
        frozen = {name: p.detach() for name, p in self.critic.named_parameters()}
        q1, q2 = functional_call(self.critic, frozen, (obs, action))
        actor_loss = -torch.min(q1, q2).mean()

        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        return {"actor_loss": actor_loss.item(), "actor_logprob": log_prob.mean().item(),
                "actor_ent": dist.entropy().sum(dim=-1).mean().item(), "actor_stddev": stddev}

    def _batch(self, replay: Any) -> tuple[torch.Tensor, ...]:
        if hasattr(replay, "sample"):
            batch = replay.sample(self.batch_size)
        elif isinstance(replay, Iterator):
            batch = next(replay)
        else:
            batch = replay
        obs, action, reward, discount, next_obs = (
            torch.as_tensor(x, device=self.device) for x in batch)
        # (B,) rewards would broadcast against (B, 1) values into a (B, B) target.
        return (obs, action.float(), reward.float().view(-1, 1), discount.float().view(-1, 1),
                next_obs)

    def state_dict(self) -> dict[str, Any]:
        """Networks and optimisers, for checkpoints."""
        return {name: getattr(self, name).state_dict() for name in self._stateful}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        for name in self._stateful:
            getattr(self, name).load_state_dict(state[name])

    _stateful = ("encoder", "actor", "critic", "critic_target",
                 "encoder_opt", "actor_opt", "critic_opt")


def resolve_device(device: str | torch.device) -> str | torch.device:
    """``"auto"`` means the GPU when there is one."""
    if str(device) == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return device


def reuse_freed_memory(enabled: bool = True) -> bool:
    """Have glibc keep freed large blocks for reuse instead of unmapping them.

    A pixel update on the CPU allocates about a GB of activations in blocks above glibc's mmap
    threshold, so every block arrives as fresh pages that fault one by one: about a quarter of
    the update's time on a 2-core box. With this the heap keeps its peak size instead.
    Process-wide; glibc only (returns False elsewhere). ``enabled=False`` restores the
    defaults (128 KiB thresholds)."""
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    mmap_bytes, trim_bytes = ((1 << 30), (1 << 31) - 1) if enabled else (128 << 10, 128 << 10)
    ok = bool(libc.mallopt(m_mmap_threshold, mmap_bytes)) and bool(
        libc.mallopt(m_trim_threshold, trim_bytes))
    if not enabled:
        libc.malloc_trim(0)
    return ok
