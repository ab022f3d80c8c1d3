"""The one-step twin-critic actor-critic on tasks with a known optimum (SB3's test_identity)."""

from __future__ import annotations

import io

import numpy as np
import torch

from spinback.learning.agent import ACTION_SIZE, Agent, ReplayBuffer
from spinback.learning.config import TrainConfig
from spinback.learning.encoder import TrajectoryEncoder
from spinback.learning.nets import build, count_parameters

STATE = 50


def _agent(**changes) -> Agent:
    """The generic TD3 agent (the paper's: no prior toward a fit's spin)."""
    return Agent(STATE, TrainConfig.paper(**changes), torch.Generator().manual_seed(0))


def test_the_physics_actor_starts_at_no_correction_and_is_held_near_it() -> None:
    """π ≡ 0 at the start (the fit's spin); with a flat critic the prior pulls it back to 0."""
    agent = Agent(STATE, TrainConfig(), torch.Generator().manual_seed(0))
    s = torch.randn(64, STATE)
    assert np.array_equal(agent.act(s), np.zeros((64, 3)))
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(1000, STATE)
    buffer.add(torch.randn(1000, STATE), rng.uniform(-1, 1, (1000, 3)), np.zeros(1000))
    with torch.no_grad():
        agent.actor.net[-1].bias.fill_(0.5)  # pushed away from the fit
    for _ in range(400):
        agent.update(buffer, rng)
    assert np.abs(agent.act(s)).mean() < 0.1


class _Identity:
    """States s ~ U(−1, 1)⁵⁰, best action a*(s) = 0.8 tanh(M s), reward −‖a − a*(s)‖²."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.m = rng.normal(size=(STATE, ACTION_SIZE)) * 1.5 / np.sqrt(STATE)

    def states(self, n: int) -> tuple[torch.Tensor, np.ndarray]:
        s = self.rng.uniform(-1, 1, (n, STATE))
        return torch.tensor(s, dtype=torch.float32), 0.8 * np.tanh(s @ self.m)


def test_agent_reaches_the_known_optimum_of_a_one_step_task() -> None:
    rng = np.random.default_rng(0)
    task = _Identity(rng)
    agent = _agent(batch_size=256)
    buffer = ReplayBuffer(20_000, STATE)
    s_test, best_test = task.states(2000)
    start = ((agent.act(s_test) - best_test) ** 2).sum(axis=1).mean()
    zero = (best_test**2).sum(axis=1).mean()
    for it in range(25):
        s, _best = task.states(100)
        a = agent.explore(s, 0.2, rng, uniform=it < 5)
        buffer.add(s, a, -((a - _best) ** 2).sum(axis=1))
        for _ in range(40):
            agent.update(buffer, rng)
    error = ((agent.act(s_test) - best_test) ** 2).sum(axis=1).mean()
    # From a random init to within a small fraction of what knowing nothing (a = 0) costs.
    assert error < 0.15 * zero
    assert error < 0.15 * start


def test_actor_steps_only_every_policy_delay_updates() -> None:
    rng = np.random.default_rng(1)
    agent = _agent(policy_delay=3, batch_size=32)
    buffer = ReplayBuffer(100, STATE)
    buffer.add(torch.randn(100, STATE), rng.uniform(-1, 1, (100, 3)), rng.uniform(-1, 1, 100))
    actor_steps = []
    for _ in range(9):
        before = [p.clone() for p in agent.actor.parameters()]
        info = agent.update(buffer, rng)
        moved = any(
            not torch.equal(a, b) for a, b in zip(before, agent.actor.parameters(), strict=True)
        )
        assert moved == ("actor_q" in info)
        actor_steps.append(moved)
    assert actor_steps == [False, False, True] * 3


def test_actor_objective_is_the_minimum_of_the_twin_critics() -> None:
    rng = np.random.default_rng(2)
    agent = _agent(policy_delay=1, batch_size=64)
    buffer = ReplayBuffer(64, STATE)
    buffer.add(torch.randn(64, STATE), rng.uniform(-1, 1, (64, 3)), rng.uniform(-1, 1, 64))
    with torch.no_grad():  # make critic 2 pessimistic everywhere: its bias is far below
        agent.critic2.net[-1].bias.fill_(-100.0)
    replay = np.random.default_rng(3)
    states, _, _ = buffer.sample(64, np.random.default_rng(3))
    info = agent.update(buffer, replay)
    # The critic step moved critic 2 a little; recompute min(Q1, Q2) at the (pre-step) actor.
    assert info["actor_q"] < -90.0  # it is critic 2's value, not critic 1's (≈ 0)
    with torch.no_grad():
        q1 = agent.critic1(states, agent.actor(states)).mean()
    assert abs(float(q1)) < 10.0


def test_the_actor_step_leaves_the_critics_weights_and_takes_the_plain_gradient() -> None:
    """The actor's loss adds nothing to the critics' weight gradients (they are the critic
    step's after an actor step), and the actor steps exactly as with the gradient taken
    through critics that are not frozen (plain autograd, the reference)."""
    rng = np.random.default_rng(5)
    agent = Agent(
        STATE, TrainConfig(policy_delay=1, batch_size=64), torch.Generator().manual_seed(0)
    )
    with torch.no_grad():
        agent.actor.net[-1].weight.normal_(0.0, 0.3, generator=torch.Generator().manual_seed(1))
    buffer = ReplayBuffer(64, STATE)
    buffer.add(torch.randn(64, STATE), rng.uniform(-1, 1, (64, 3)), rng.uniform(-1, 1, 64))
    reference = Agent(STATE, agent.config, torch.Generator().manual_seed(0))
    reference.load_state_dict(agent.state_dict())
    states, actions, rewards = buffer.sample(64, np.random.default_rng(6))

    info = agent.update(buffer, np.random.default_rng(6))
    assert "actor_q" in info

    # The reference: the same critic step, then the actor's loss through unfrozen critics.
    loss = torch.nn.functional.mse_loss(reference.critic1(states, actions), rewards)
    loss = loss + torch.nn.functional.mse_loss(reference.critic2(states, actions), rewards)
    reference.critic_optimizer.zero_grad(set_to_none=True)
    loss.backward()
    reference.critic_optimizer.step()
    critics = [*agent.critic1.parameters(), *agent.critic2.parameters()]
    reference_critics = [*reference.critic1.parameters(), *reference.critic2.parameters()]
    for a, b in zip(critics, reference_critics, strict=True):
        assert torch.equal(a.grad, b.grad)  # the critic step's gradient, nothing added
    pi = reference.actor(states)
    q = torch.minimum(reference.critic1(states, pi), reference.critic2(states, pi))
    actor_loss = -q.mean() + reference.config.actor_prior_weight * (pi**2).sum(-1).mean()
    reference.actor_optimizer.zero_grad(set_to_none=True)
    actor_loss.backward()
    assert any(
        not torch.equal(a.grad, b.grad) for a, b in zip(critics, reference_critics, strict=True)
    )  # plain autograd did add the actor loss's gradient to the critics' weights
    reference.actor_optimizer.step()
    for a, b in zip(agent.actor.parameters(), reference.actor.parameters(), strict=True):
        assert torch.equal(a, b)
    for a, b in zip(agent.critic1.parameters(), reference.critic1.parameters(), strict=True):
        assert torch.equal(a, b)


def test_exploration_stays_in_the_box() -> None:
    rng = np.random.default_rng(4)
    agent = _agent()
    s = torch.randn(1000, STATE)
    for uniform in (True, False):
        a = agent.explore(s, 2.0, rng, uniform=uniform)
        assert a.shape == (1000, 3) and np.all(np.abs(a) <= 1.0)
    noiseless = agent.explore(s, 0.0, rng, uniform=False)
    np.testing.assert_allclose(noiseless, agent.act(s))


def test_replay_buffer_is_a_ring_and_round_trips() -> None:
    buffer = ReplayBuffer(5, 2)
    for k in range(3):
        buffer.add(torch.full((3, 2), float(k)), np.full((3, 3), k), np.full(3, k))
    assert buffer.size == 5
    # 9 transitions through 5 slots: the last write ended at slot 9 % 5 = 4.
    assert buffer.head == 4
    # Batch 0 wrote slots 0-2, batch 1 slots 3, 4, 0, batch 2 slots 1-3.
    assert buffer.rewards.tolist() == [1.0, 2.0, 2.0, 2.0, 1.0]
    copy = ReplayBuffer(5, 2)
    copy.load_state_dict(buffer.state_dict())
    assert torch.equal(copy.states, buffer.states) and copy.head == buffer.head
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    for x, y in zip(buffer.sample(4, rng_a), copy.sample(4, rng_b), strict=True):
        assert torch.equal(x, y)


def _numel(*modules: torch.nn.Module) -> int:
    return sum(p.numel() for m in modules for p in m.parameters())


def test_parameter_count_matches_the_architecture() -> None:
    agent = _agent()
    encoder = build(TrajectoryEncoder, torch.Generator().manual_seed(0))
    # LSTM 3→50 (torch keeps two bias vectors), actor 50→64→64→3, twin critics 53→32→32→1.
    assert _numel(encoder.lstm) == 4 * 50 * (3 + 50) + 2 * 4 * 50
    assert _numel(agent.actor) == (50 * 64 + 64) + (64 * 64 + 64) + (64 * 3 + 3)
    assert _numel(agent.critic1, agent.critic2) == 2 * ((53 * 32 + 32) + (32 * 32 + 32) + 33)
    counts = agent.parameter_count()
    assert counts == {"actor": _numel(agent.actor), "critics": _numel(agent.critic1, agent.critic2)}
    assert count_parameters(encoder.lstm) == _numel(encoder.lstm)
    # docs/performance.md's 24,253; the encoder's pre-training head is not counted. (The paper,
    # §IV-A, reports 22,981 for its networks without saying which layers it counts.)
    assert _numel(encoder.lstm, agent.actor, agent.critic1, agent.critic2) == 24_253


def test_state_dict_round_trip_restores_the_same_updates() -> None:
    rng = np.random.default_rng(5)
    buffer = ReplayBuffer(200, STATE)
    buffer.add(torch.randn(200, STATE), rng.uniform(-1, 1, (200, 3)), rng.uniform(-1, 1, 200))
    a = _agent(batch_size=32)
    for _ in range(5):
        a.update(buffer, rng)
    # Through bytes, as a checkpoint does (an in-memory optimiser state dict shares tensors).
    raw = io.BytesIO()
    torch.save(a.state_dict(), raw)
    raw.seek(0)
    b = _agent(batch_size=32)
    b.load_state_dict(torch.load(raw, weights_only=True))
    ra, rb = np.random.default_rng(6), np.random.default_rng(6)
    for _ in range(4):
        assert a.update(buffer, ra) == b.update(buffer, rb)
    s = torch.randn(10, STATE)
    np.testing.assert_array_equal(a.act(s), b.act(s))
