"""Replay buffer that stores each frame once and builds frame stacks and n-step returns when
sampled.

Each env writes its own episode stream into its own ring of ``capacity // num_envs`` time
steps, so a stream's steps sit next to each other and a stack or an n-step window is index
arithmetic. Slot ``t`` of a stream holds the frame seen at ``t`` and the action, reward and
termination that led to it (nothing for an episode's first frame), as in the reference's
episode files. A transition starts at a frame whose n-step window is complete: ``nstep`` later
steps of its episode, or fewer when the episode ended, cut there (no bootstrap after a
termination; ``discount**k`` after a time limit). Stacks repeat an episode's first frame
rather than reach into the previous episode, like the reference's frame-stack wrapper.

Everything lives on one torch device, so on a GPU nothing crosses the bus to sample. Frames are
allocated uninitialised: their pages are only resident once written.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch


class ReplayBuffer:
    """``start`` a stream with an episode's first observation, ``add`` each step after it,
    ``sample`` batches ``(obs, action, reward, discount, next_obs)``.

    Observations are single frames (``obs_shape``, e.g. (3, 84, 84) uint8, or (D,) float
    states); sampled ones are ``frame_stack`` of them concatenated along the first dim, oldest
    first. Reward and discount come as (B, 1).
    """

    def __init__(self, obs_shape: Sequence[int], action_shape: Sequence[int], capacity: int,
                 num_envs: int = 1, frame_stack: int = 1, nstep: int = 1,
                 discount: float = 0.99, obs_dtype: torch.dtype = torch.uint8,
                 device: str | torch.device = "cpu"):
        self.obs_shape, self.action_shape = tuple(obs_shape), tuple(action_shape)
        self.num_envs, self.frame_stack, self.nstep = num_envs, frame_stack, nstep
        self.discount = discount
        self.device = torch.device(device)
        self.stream_capacity = capacity // num_envs
        if self.stream_capacity < frame_stack + nstep + 1:
            raise ValueError(f"capacity {capacity} is too small for {num_envs} envs with "
                             f"frame_stack={frame_stack}, nstep={nstep}")
        shape, dev = (num_envs, self.stream_capacity), self.device
        self.obs = torch.empty(shape + self.obs_shape, dtype=obs_dtype, device=dev)
        self.action = torch.zeros(shape + self.action_shape, dtype=torch.float32, device=dev)
        self.reward = torch.zeros(shape, dtype=torch.float32, device=dev)
        self.not_terminal = torch.zeros(shape, dtype=torch.float32, device=dev)
        self.last = torch.zeros(shape, dtype=torch.bool, device=dev)
        self.episode_step = torch.zeros(shape, dtype=torch.long, device=dev)
        self.valid = torch.zeros(shape, dtype=torch.bool, device=dev)
        self.written = torch.zeros(num_envs, dtype=torch.long, device=dev)
        self.current_step = torch.zeros(num_envs, dtype=torch.long, device=dev)
        self.open = torch.zeros(num_envs, dtype=torch.bool, device=dev)

    def __len__(self) -> int:
        """Transitions that can be sampled now."""
        return int(self.valid.sum())

    def start(self, obs: Any, env_ids: Any = None) -> None:
        """Begin new episodes in the given envs (all by default) with their first frames."""
        envs = self._env_ids(env_ids)
        self._write(envs, obs, torch.zeros(len(envs), *self.action_shape, device=self.device),
                    torch.zeros(len(envs), device=self.device),
                    torch.zeros(len(envs), dtype=torch.bool, device=self.device),
                    torch.zeros(len(envs), dtype=torch.bool, device=self.device),
                    first=True)

    def add(self, action: Any, reward: Any, next_obs: Any, terminated: Any, truncated: Any,
            env_ids: Any = None) -> None:
        """Append one step to each given env's episode: the action taken, the reward and the
        frame that followed, and whether the episode ended there (terminated: no bootstrap;
        truncated: a time limit). An ended stream needs ``start`` before its next ``add``."""
        envs = self._env_ids(env_ids)
        if not bool(self.open[envs].all()):
            raise RuntimeError("add() on an env whose episode has not been started")
        n = len(envs)
        self._write(envs, next_obs, self._as(action, torch.float32).view(n, *self.action_shape),
                    self._as(reward, torch.float32).view(n),
                    self._as(terminated, torch.bool).view(n),
                    self._as(truncated, torch.bool).view(n), first=False)

    def _write(self, envs: torch.Tensor, obs: Any, action: torch.Tensor, reward: torch.Tensor,
               terminated: torch.Tensor, truncated: torch.Tensor, first: bool) -> None:
        cap = self.stream_capacity
        slot = self.written[envs] % cap
        # The frame being overwritten is the oldest of its stream: transitions whose stacks
        # reach back to it go too.
        for back in range(self.frame_stack):
            self.valid[envs, (slot + back) % cap] = False

        step = torch.zeros_like(slot) if first else self.current_step[envs] + 1
        done = terminated | truncated
        self.obs[envs, slot] = self._as(obs, self.obs.dtype).view(len(envs), *self.obs_shape)
        self.action[envs, slot] = action
        self.reward[envs, slot] = reward
        self.not_terminal[envs, slot] = (~terminated).float()
        self.last[envs, slot] = done
        self.episode_step[envs, slot] = step

        # Windows completed by this step: the one starting nstep back, and at an episode's end
        # every shorter one after it.
        for back in range(1, self.nstep + 1):
            complete = step >= back
            if back < self.nstep:
                complete &= done
            self.valid[envs[complete], (slot[complete] - back) % cap] = True

        self.current_step[envs] = step
        self.written[envs] += 1
        self.open[envs] = ~done

    def sample(self, batch_size: int) -> tuple[torch.Tensor, ...]:
        """``batch_size`` transitions drawn uniformly (with replacement) from all valid ones."""
        candidates = self.valid.view(-1).nonzero().squeeze(1)
        if len(candidates) == 0:
            raise RuntimeError("the replay buffer holds no complete transition yet")
        flat = candidates[torch.randint(len(candidates), (batch_size,), device=self.device)]
        env, slot = flat // self.stream_capacity, flat % self.stream_capacity

        reward = torch.zeros(batch_size, device=self.device)
        discount = torch.ones(batch_size, device=self.device)
        alive = torch.ones(batch_size, dtype=torch.bool, device=self.device)
        ahead = torch.zeros_like(slot)
        for k in range(1, self.nstep + 1):
            s = (slot + k) % self.stream_capacity
            reward += torch.where(alive, discount * self.reward[env, s], 0.0)
            discount = torch.where(alive, discount * self.discount * self.not_terminal[env, s],
                                   discount)
            ahead += alive.long()
            alive &= ~self.last[env, s]
        next_slot = (slot + ahead) % self.stream_capacity
        action = self.action[env, (slot + 1) % self.stream_capacity]
        return (self._stack(env, slot), action, reward.unsqueeze(1), discount.unsqueeze(1),
                self._stack(env, next_slot))

    def _stack(self, env: torch.Tensor, slot: torch.Tensor) -> torch.Tensor:
        """Frames ``slot - frame_stack + 1 .. slot``, the episode's first frame standing in for
        those before it."""
        back = torch.arange(self.frame_stack - 1, -1, -1, device=self.device)
        back = torch.minimum(back[None], self.episode_step[env, slot][:, None])
        rows = env[:, None] * self.stream_capacity + (slot[:, None] - back) % self.stream_capacity
        # index_select copies whole frames at once; advanced indexing goes element by element.
        frames = self.obs.view(-1, *self.obs_shape).index_select(0, rows.view(-1))
        return frames.view(len(env), -1, *self.obs_shape[1:])

    def _env_ids(self, env_ids: Any) -> torch.Tensor:
        if env_ids is None:
            return torch.arange(self.num_envs, device=self.device)
        ids = torch.as_tensor(env_ids, device=self.device)
        if ids.dtype == torch.bool:
            ids = ids.nonzero().squeeze(1)
        return ids.long().view(-1)

    def _as(self, x: Any, dtype: torch.dtype) -> torch.Tensor:
        return torch.as_tensor(x, device=self.device).to(dtype)

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume; frames only for the slots written so far."""
        used = int(self.written.max().clamp(max=self.stream_capacity))
        state = {name: getattr(self, name)[:, :used].clone() for name in self._per_slot}
        state.update({name: getattr(self, name).clone() for name in self._per_env})
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name in self._per_slot:
            value = state[name]
            getattr(self, name)[:, :value.shape[1]] = value.to(self.device)
        for name in self._per_env:
            getattr(self, name).copy_(state[name])

    _per_slot = ("obs", "action", "reward", "not_terminal", "last", "episode_step", "valid")
    _per_env = ("written", "current_step", "open")


class FrameStack:
    """The acting side of the buffer's stacks: the last ``k`` frames per env, the first frame
    repeated after a reset, concatenated along the first dim."""

    def __init__(self, k: int):
        self.k = k
        self.frames: torch.Tensor | None = None

    def reset(self, obs: torch.Tensor, env_ids: Any = None) -> torch.Tensor:
        obs = torch.as_tensor(obs)
        if env_ids is None or self.frames is None:
            self.frames = obs.unsqueeze(1).repeat_interleave(self.k, dim=1)
        else:
            self.frames[env_ids] = obs.unsqueeze(1).repeat_interleave(self.k, dim=1)
        return self.stacked()

    def step(self, obs: torch.Tensor) -> torch.Tensor:
        if self.frames is None:
            raise RuntimeError("FrameStack.step() before reset()")
        self.frames = torch.cat([self.frames[:, 1:], torch.as_tensor(obs).unsqueeze(1)], dim=1)
        return self.stacked()

    def stacked(self) -> torch.Tensor:
        assert self.frames is not None
        return self.frames.flatten(1, 2)
