"""DrQ-v2 agent: schedule, augmentation, noise, acting and updates on tiny shapes."""

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from psl_ms.agents import (
    DrQV2Agent,
    RandomShiftsAug,
    ReplayBuffer,
    TruncatedNormal,
    make_agent,
    make_replay,
    schedule,
)

TINY = dict(feature_dim=8, hidden_dim=32, batch_size=16)


def test_schedule_values():
    spec = "linear(1.0,0.1,500000)"
    assert schedule(spec, 0) == 1.0
    assert schedule(spec, 250_000) == pytest.approx(0.55)
    assert schedule(spec, 500_000) == pytest.approx(0.1)
    assert schedule(spec, 2_000_000) == pytest.approx(0.1)
    assert schedule("linear(1.0, 0.1, 500000)", 100_000) == pytest.approx(0.82)
    assert schedule("0.2", 123) == 0.2 and schedule(0.3, 5) == 0.3
    spec = "step_linear(1.0,0.5,100,0.1,200)"
    assert schedule(spec, 50) == pytest.approx(0.75)
    assert schedule(spec, 200) == pytest.approx(0.3)
    assert schedule(spec, 1000) == pytest.approx(0.1)
    with pytest.raises(ValueError):
        schedule("cosine(1,0,10)", 0)


def seeded_shifts(seed, n, pad):
    """The (dx, dy) the augmentation draws after ``torch.manual_seed(seed)``."""
    torch.manual_seed(seed)
    return torch.randint(0, 2 * pad + 1, (n, 1, 1, 2), dtype=torch.float32).long().view(n, 2)


def test_random_shift_hand_computed():
    image = torch.arange(9, dtype=torch.uint8).view(1, 1, 3, 3).repeat(64, 1, 1, 1)
    torch.manual_seed(0)
    out = RandomShiftsAug(pad=1)(image)
    shifts = seeded_shifts(0, 64, 1)
    expected = {  # replicate-padded by one, then the 3x3 window at (dy, dx)
        (0, 0): [[0, 0, 1], [0, 0, 1], [3, 3, 4]],
        (1, 1): [[0, 1, 2], [3, 4, 5], [6, 7, 8]],
        (2, 2): [[4, 5, 5], [7, 8, 8], [7, 8, 8]],
        (2, 0): [[3, 3, 4], [6, 6, 7], [6, 6, 7]],
        (0, 2): [[1, 2, 2], [1, 2, 2], [4, 5, 5]],
    }
    seen = set()
    for (dx, dy), o in zip(shifts.tolist(), out[:, 0].tolist(), strict=True):
        if (dy, dx) in expected:
            assert o == expected[(dy, dx)]
            seen.add((dy, dx))
    assert len(seen) >= 3


def test_random_shift_is_replicate_pad_then_crop():
    rng = np.random.default_rng(0)
    images = torch.as_tensor(rng.integers(0, 256, (32, 6, 12, 12), dtype=np.uint8))
    torch.manual_seed(1)
    out = RandomShiftsAug(pad=4)(images)
    assert out.shape == images.shape and out.dtype == torch.uint8
    assert out.is_contiguous(memory_format=torch.channels_last)
    padded = np.pad(images.numpy(), ((0, 0), (0, 0), (4, 4), (4, 4)), mode="edge")
    for i, (dx, dy) in enumerate(seeded_shifts(1, 32, 4).tolist()):
        assert np.array_equal(out[i].numpy(), padded[i, :, dy:dy + 12, dx:dx + 12])


def test_truncated_normal_bounds_and_clip():
    mu = torch.tensor([[-0.99, 0.0, 0.99]]).repeat(4000, 1)
    dist = TruncatedNormal(mu, torch.full_like(mu, 1.0))
    x = dist.sample(clip=0.3)
    assert (x > -1).all() and (x < 1).all()
    assert ((x - mu).abs() <= 0.3 + 1e-6).all()
    assert dist.sample().std() > 0.3  # unclipped noise is wider
    loc = mu.clone().requires_grad_()
    TruncatedNormal(loc, torch.ones_like(mu)).sample(clip=0.3).sum().backward()
    assert torch.equal(loc.grad, torch.ones_like(mu))  # straight-through clamp


def pixel_agent(**kw):
    return DrQV2Agent((9, 24, 24), (3,), num_expl_steps=10, **{**TINY, **kw})


def test_act_shapes_bounds_and_modes():
    torch.manual_seed(0)
    agent = pixel_agent()
    obs = np.random.default_rng(0).integers(0, 256, (9, 24, 24), dtype=np.uint8)
    action = agent.act(obs, step=100, eval_mode=False)
    assert isinstance(action, np.ndarray) and action.shape == (3,)
    assert np.all(np.abs(action) < 1)
    assert np.array_equal(agent.act(obs, 100, True), agent.act(obs, 100, True))
    batch = torch.as_tensor(np.stack([obs] * 5))
    actions = agent.act(batch, step=0, eval_mode=False)
    assert isinstance(actions, torch.Tensor) and actions.shape == (5, 3)
    assert (actions.abs() <= 1).all() and actions.std() > 0.1  # uniform exploration
    assert torch.allclose(agent.act(batch, 0, True), torch.as_tensor(agent.act(obs, 0, True)))


def filled_replay(frame_shape, action_dim, dtype, episodes=3, length=12):
    buf = ReplayBuffer(frame_shape, (action_dim,), 500, num_envs=2,
                       frame_stack=3 if len(frame_shape) == 3 else 1, nstep=3, discount=0.99,
                       obs_dtype=dtype)

    def frame():
        if dtype == torch.uint8:
            return torch.randint(0, 256, (2, *frame_shape), dtype=torch.uint8)
        return torch.randn(2, *frame_shape)

    for _ in range(episodes):
        buf.start(frame())
        for t in range(length):
            buf.add(torch.rand(2, action_dim) * 2 - 1, torch.rand(2), frame(),
                    torch.zeros(2, dtype=torch.bool), torch.full((2,), t == length - 1))
    return buf


def test_pixel_update_runs_with_finite_losses_and_soft_target():
    torch.manual_seed(0)
    agent = pixel_agent()
    replay = filled_replay((3, 24, 24), 3, torch.uint8)
    assert agent.update(replay, step=1) == {}  # updates every second step only
    target_before = [p.clone() for p in agent.critic_target.parameters()]
    encoder_before = [p.clone() for p in agent.encoder.parameters()]
    metrics = agent.update(replay, step=2)
    assert {"critic_loss", "actor_loss", "critic_q1", "critic_target_q", "batch_reward",
            "actor_ent", "actor_logprob"} <= set(metrics)
    assert all(math.isfinite(v) for v in metrics.values())
    assert any(not torch.equal(a, b)
               for a, b in zip(encoder_before, agent.encoder.parameters(), strict=True))
    for old, new, online in zip(target_before, agent.critic_target.parameters(),
                                agent.critic.parameters(), strict=True):
        assert torch.allclose(new, 0.99 * old + 0.01 * online, atol=1e-6)


def test_actor_update_matches_plain_backward_through_critic():
    """Detaching the critic's weights must not change the actor's loss or gradients."""
    torch.manual_seed(0)
    agent = pixel_agent()
    features = torch.randn(16, agent.encoder.repr_dim)
    torch.manual_seed(1)
    dist = agent.actor(features, 0.5)
    action = dist.sample(clip=0.3)
    loss = -torch.min(*agent.critic(features, action)).mean()
    expected = torch.autograd.grad(loss, list(agent.actor.parameters()))

    before = [p.clone() for p in agent.actor.parameters()]
    agent.actor_opt = torch.optim.SGD(agent.actor.parameters(), lr=1.0)  # step = -gradient
    agent.stddev_schedule = 0.5
    torch.manual_seed(1)
    metrics = agent.update_actor(features, step=0)
    assert metrics["actor_loss"] == pytest.approx(loss.item(), rel=1e-6)
    for p, b, g in zip(agent.actor.parameters(), before, expected, strict=True):
        assert torch.allclose(b - p, g, atol=1e-6)
    assert all(p.grad is None for p in agent.critic.parameters())


def test_state_variant_learns_a_fixed_batch():
    torch.manual_seed(0)
    agent = DrQV2Agent((10,), (2,), encoder="mlp", state_hidden_dim=32, lr=1e-3, **TINY)
    replay = filled_replay((10,), 2, torch.float32)
    batch = replay.sample(16)
    assert batch[0].shape == (16, 10) and batch[0].dtype == torch.float32
    first = agent.update(batch, 0)["critic_loss"]
    for _ in range(30):
        last = agent.update(batch, 0)["critic_loss"]
    assert math.isfinite(last) and last < first
    action = agent.act(np.zeros(10, dtype=np.float32), step=10**6, eval_mode=False)
    assert action.shape == (2,) and np.all(np.abs(action) < 1)
    with pytest.raises(ValueError):
        DrQV2Agent((3, 24, 24), (2,), encoder="mlp")


def test_critic_layernorm_bounds_what_a_head_can_extrapolate_to():
    """With LayerNorm in the heads, a head's last hidden layer has norm at most sqrt(width)
    whatever comes in, so |Q| <= |w_last| sqrt(width) + |b_last|: far-off inputs cannot drive
    Q up. Off, the heads are DrQ-v2's, layer for layer (old checkpoints load)."""
    from psl_ms.agents import Critic

    torch.manual_seed(0)
    plain, normed = Critic(6, (2,), 8, 32), Critic(6, (2,), 8, 32, layernorm=True)
    assert [k for k in plain.state_dict() if k.startswith("Q1.")] == [
        "Q1.0.weight", "Q1.0.bias", "Q1.2.weight", "Q1.2.bias", "Q1.4.weight", "Q1.4.bias"]
    assert sum(isinstance(m, torch.nn.LayerNorm) for m in normed.Q1) == 2
    obs = torch.randn(64, 6)
    for far in (1.0, 1e3):
        q_plain = plain(obs, far * torch.randn(64, 2))[0].abs().max()
        q_normed = normed(obs, far * torch.randn(64, 2))[0].abs().max()
        last = normed.Q1[-1]
        assert q_normed <= last.weight.norm() * math.sqrt(32) + last.bias.abs() + 1e-4
    assert q_plain > 20 * q_normed  # the plain head grows with its input


def test_encoder_leaves_float_input_alone():
    agent = pixel_agent()
    obs = torch.full((2, 9, 24, 24), 255.0).contiguous(memory_format=torch.channels_last)
    agent.encoder(obs)
    assert (obs == 255).all()


def test_config_builds_matching_agent_and_replay_and_state_round_trip():
    cfg = dict(name="drqv2_state", encoder="mlp", device="cpu", frame_stack=2, nstep=3,
               discount=0.99, replay_capacity=100, **TINY)
    agent = make_agent(cfg, (5,), (2,))
    replay = make_replay(cfg, (5,), (2,), num_envs=2)
    assert agent.obs_shape == (10,) and replay.obs.dtype == torch.float32
    with pytest.raises(ValueError):
        make_agent({**cfg, "learning_rate": 1.0}, (5,), (2,))
    copy = make_agent(cfg, (5,), (2,))
    copy.load_state_dict(agent.state_dict())
    obs = torch.randn(3, 10)
    assert torch.equal(copy.act(obs, 0, True), agent.act(obs, 0, True))


@pytest.mark.parametrize("key, value, expected", [
    ("lr", "abc", "agent.lr must be a float, got 'abc'"),
    ("lr", True, "agent.lr must be a float"),
    ("lr", -1e-4, "agent.lr must be > 0"),
    ("batch_size", 256.5, "agent.batch_size must be an int"),
    ("batch_size", "256", "agent.batch_size must be an int, got '256' (str)"),
    ("channels_last", "yes", "agent.channels_last must be a bool"),
    ("channels_last", 1, "agent.channels_last must be a bool"),
    ("stddev_schedule", "cosine(1,0,10)", "agent.stddev_schedule must be a number"),
    ("stddev_schedule", "linear(1,0.1,0)", "agent.stddev_schedule must be a number"),
    ("stddev_schedule", [1, 2], "agent.stddev_schedule must be a str or float"),
    ("encoder", "resnet", "agent.encoder must be 'conv' or 'mlp'"),
    ("device", 3, "agent.device must be a str or device"),
    ("nstep", 1.5, "agent.nstep must be an int"),
    ("discount", 1.5, "agent.discount must be in [0, 1]"),
    ("discount", "0.99", "agent.discount must be a float"),
    ("replay_capacity", None, "agent.replay_capacity must be an int"),
    ("name", 3, "agent.name must be a str"),
])
def test_agent_settings_are_type_checked_with_the_key_named(key, value, expected):
    """A bad value fails up front with the key, what it must be and the value: not inside
    torch's Adam after the env is built (``agent.lr=abc`` gave ``TypeError: '<=' ...``)."""
    from psl_ms.agents import check_agent_config

    cfg = dict(encoder="mlp", device="cpu", frame_stack=1, nstep=3, discount=0.99,
               replay_capacity=100, **TINY)
    with pytest.raises(ValueError) as err:
        check_agent_config({**cfg, key: value})
    assert str(err.value).startswith(expected), str(err.value)
    with pytest.raises(ValueError, match=f"agent.{key} must"):
        make_agent({**cfg, key: value}, (5,), (2,))


def test_agent_check_accepts_the_shipped_configs_and_ints_for_floats():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from psl_ms.agents import check_agent_config

    conf = Path(__file__).resolve().parents[1] / "psl_ms" / "conf" / "agent"
    for name in ("drqv2", "drqv2_state"):
        with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
            composed = compose(name, overrides=["lr=1", "discount=1"])
            bad = compose(name, overrides=["lr=abc"])
        checked = check_agent_config(OmegaConf.to_container(composed))
        assert checked["lr"] == 1 and checked["name"] == name
        # The CPU recipe for state runs; the pixel config is DrQ-v2's.
        assert (checked["hidden_dim"], checked["critic_layernorm"]) == (
            (256, True) if name == "drqv2_state" else (1024, False))
        assert check_agent_config(composed) == checked  # a DictConfig as the trainer has it
        with pytest.raises(ValueError, match=r"agent.lr must be a float, got 'abc' \(str\)"):
            check_agent_config(bad)
    assert check_agent_config({"stddev_schedule": 0.2,
                               "device": "auto"})["stddev_schedule"] == 0.2
    # torch threads are the CLI's (train.torch_threads), not an agent setting
    with pytest.raises(ValueError, match="unknown agent settings"):
        check_agent_config({"torch_threads": 1})
    with pytest.raises(ValueError, match="replay_capacity is required"):
        make_replay(dict(encoder="mlp", device="cpu"), (5,), (2,))
