"""Replay buffer: n-step returns, frame stacks, episode boundaries and the ring, checked against
hand-computed values. Observations encode their time step so every sample can be looked up."""

import pytest
import torch

from psl_ms.agents import FrameStack, ReplayBuffer


def state_buffer(nstep=3, discount=0.5, capacity=100, num_envs=1, frame_stack=1):
    return ReplayBuffer((1,), (1,), capacity, num_envs=num_envs, frame_stack=frame_stack,
                        nstep=nstep, discount=discount, obs_dtype=torch.float32)


def run_episode(buf, values, rewards, terminated, env_ids=None):
    """First frame ``values[0]``, then one step per later value; the action of step t is t."""
    n = 1 if env_ids is None else len(env_ids)
    buf.start(torch.full((n, 1), float(values[0])), env_ids)
    for t, (v, r) in enumerate(zip(values[1:], rewards, strict=True), start=1):
        end = t == len(rewards)
        buf.add(torch.full((n, 1), float(t)), torch.full((n,), float(r)),
                torch.full((n, 1), float(v)), torch.full((n,), end and terminated),
                torch.full((n,), end and not terminated), env_ids)


def by_obs(batch):
    """{obs value: (action, reward, discount, next_obs value)} over a batch."""
    obs, action, reward, discount, next_obs = batch
    table = {}
    for i in range(len(obs)):
        row = (action[i, 0].item(), reward[i, 0].item(), discount[i, 0].item(),
               next_obs[i, 0].item())
        assert table.setdefault(obs[i, 0].item(), row) == row
    return table


@pytest.mark.parametrize("terminated", [True, False])
def test_nstep_returns_cut_at_episode_end(terminated):
    buf = state_buffer()
    run_episode(buf, [0, 1, 2, 3, 4, 5], [1, 2, 3, 4, 5], terminated)
    assert len(buf) == 5  # every frame but the last starts a transition
    table = by_obs(buf.sample(2000))
    # gamma = 0.5: r1 + r2/2 + r3/4; after a termination nothing is bootstrapped, after a time
    # limit the bootstrap keeps gamma**k for the k steps taken.
    tail = [0.0, 0.0, 0.0] if terminated else [0.125, 0.25, 0.5]
    assert table == {
        0.0: (1.0, 2.75, 0.125, 3.0),
        1.0: (2.0, 4.5, 0.125, 4.0),
        2.0: (3.0, 6.25, tail[0], 5.0),
        3.0: (4.0, 6.5, tail[1], 5.0),
        4.0: (5.0, 5.0, tail[2], 5.0),
    }


def test_open_episode_waits_for_complete_windows():
    buf = state_buffer()
    buf.start(torch.zeros(1, 1))
    for t in range(1, 3):
        buf.add(torch.zeros(1, 1), torch.ones(1), torch.full((1, 1), float(t)),
                torch.zeros(1, dtype=torch.bool), torch.zeros(1, dtype=torch.bool))
    assert len(buf) == 0
    with pytest.raises(RuntimeError):
        buf.sample(4)
    buf.add(torch.zeros(1, 1), torch.ones(1), torch.full((1, 1), 3.0),
            torch.zeros(1, dtype=torch.bool), torch.zeros(1, dtype=torch.bool))
    assert len(buf) == 1
    obs, _, reward, discount, next_obs = buf.sample(8)
    assert (obs == 0).all() and (next_obs == 3).all()
    assert torch.allclose(reward, torch.full((8, 1), 1.75))
    assert torch.allclose(discount, torch.full((8, 1), 0.125))


def test_add_needs_a_started_episode():
    buf = state_buffer()
    with pytest.raises(RuntimeError):
        buf.add(torch.zeros(1, 1), torch.zeros(1), torch.zeros(1, 1), False, False)
    run_episode(buf, [0, 1], [1], terminated=True)
    with pytest.raises(RuntimeError):
        buf.add(torch.zeros(1, 1), torch.zeros(1), torch.zeros(1, 1), False, False)


def test_frame_stacks_repeat_first_frame_and_stay_in_episode():
    buf = ReplayBuffer((1, 2, 2), (1,), 64, frame_stack=3, nstep=1, discount=0.9)
    for episode in (1, 2):
        values = [10 * episode + t for t in range(5)]
        buf.start(torch.full((1, 1, 2, 2), values[0], dtype=torch.uint8))
        for t, v in enumerate(values[1:], start=1):
            buf.add([[0.0]], [0.0], torch.full((1, 1, 2, 2), v, dtype=torch.uint8),
                    [False], [t == 4])
    obs, _, _, _, next_obs = buf.sample(3000)
    assert obs.shape == (3000, 3, 2, 2) and obs.dtype == torch.uint8
    stacks = {tuple(o[:, 0, 0].tolist()): tuple(n[:, 0, 0].tolist())
              for o, n in zip(obs, next_obs, strict=True)}
    assert stacks == {
        (10, 10, 10): (10, 10, 11), (10, 10, 11): (10, 11, 12), (10, 11, 12): (11, 12, 13),
        (11, 12, 13): (12, 13, 14),
        (20, 20, 20): (20, 20, 21), (20, 20, 21): (20, 21, 22), (20, 21, 22): (21, 22, 23),
        (21, 22, 23): (22, 23, 24),
    }


def test_streams_of_many_envs_do_not_mix():
    buf = ReplayBuffer((1,), (1,), 300, num_envs=3, nstep=2, discount=1.0,
                       obs_dtype=torch.float32)
    # env e sees frames 100 e + t; episodes of different lengths, batched and partial adds.
    lengths = torch.tensor([3, 5, 7])
    t = torch.zeros(3)
    buf.start((100 * torch.arange(3.0) + t)[:, None])
    for _ in range(20):
        t += 1
        ended = t >= lengths
        buf.add(t[:, None], torch.ones(3), (100 * torch.arange(3.0) + t)[:, None],
                torch.zeros(3, dtype=torch.bool), ended)
        if ended.any():
            t[ended] = 0
            ids = ended.nonzero().squeeze(1)
            buf.start((100 * ids.float() + 0)[:, None], env_ids=ids)
    obs, action, reward, discount, next_obs = buf.sample(2000)
    env, step = obs[:, 0] // 100, obs[:, 0] % 100
    assert torch.equal(next_obs[:, 0] // 100, env)
    ahead = next_obs[:, 0] % 100 - step
    assert set(ahead.tolist()) == {1.0, 2.0}
    assert torch.equal(reward[:, 0], ahead)  # discount 1: the sum of the steps taken
    assert torch.equal(action[:, 0], step + 1)
    # a window is only cut short at its episode's end
    assert torch.equal(ahead == 1, step + 1 == lengths[env.long()].float())
    # every frame but an episode's last starts a transition
    assert set(obs[:, 0].tolist()) == {100.0 * e + s for e in range(3) for s in range(3 + 2 * e)}


def test_ring_overwrites_oldest_and_keeps_samples_consistent():
    buf = ReplayBuffer((1, 1, 1), (1,), 12, frame_stack=2, nstep=3, discount=1.0)
    frame = 0
    buf.start(torch.full((1, 1, 1, 1), frame, dtype=torch.uint8))
    for t in range(1, 41):
        frame += 1
        buf.add([[float(frame)]], [1.0], torch.full((1, 1, 1, 1), frame, dtype=torch.uint8),
                [False], [t % 7 == 0])
        if t % 7 == 0:
            frame += 1
            buf.start(torch.full((1, 1, 1, 1), frame, dtype=torch.uint8))
        if t < 12:
            continue
        assert len(buf) <= 12
        obs, action, reward, _, next_obs = buf.sample(200)
        newest = obs[:, 1, 0, 0].long()
        # only the last 12 frames are held; a stack's older frame is its predecessor or a
        # repeat of the episode's first frame, never a frame written over it
        assert (newest > frame - 12).all()
        older = obs[:, 0, 0, 0].long()
        assert ((older == newest - 1) | (older == newest)).all()
        assert (next_obs[:, 1, 0, 0].long() - newest == reward[:, 0].long()).all()
        assert torch.equal(action[:, 0].long(), newest + 1)


def test_state_dict_round_trip():
    buf = state_buffer()
    run_episode(buf, [0, 1, 2, 3, 4, 5], [1, 2, 3, 4, 5], terminated=True)
    copy = state_buffer()
    copy.load_state_dict(buf.state_dict())
    torch.manual_seed(0)
    expected = buf.sample(64)
    torch.manual_seed(0)
    for a, b in zip(expected, copy.sample(64), strict=True):
        assert torch.equal(a, b)


def test_frame_stack_helper_matches_buffer_stacks():
    stack = FrameStack(3)
    out = stack.reset(torch.tensor([[1.0], [5.0]]))
    assert out.tolist() == [[1, 1, 1], [5, 5, 5]]
    stack.step(torch.tensor([[2.0], [6.0]]))
    out = stack.reset(torch.tensor([[9.0]]), env_ids=torch.tensor([1]))
    assert out.tolist() == [[1, 1, 2], [9, 9, 9]]
    assert stack.step(torch.tensor([[3.0], [10.0]])).tolist() == [[1, 2, 3], [9, 9, 10]]
