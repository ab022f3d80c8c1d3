"""The paper's one-step twin-critic actor-critic (§III-B), in one file, top to bottom.

An episode is one decision: state s (the encoder's 50-d LSTM state of the incoming ball) →
action a (the actor's relative spin, 3-d, tanh-bounded) → the deploy function strokes the ball
→ reward r (Eq. 24) → done. The learner is TD3 (Fujimoto et al. 2018) cut down to what still
does something when nothing follows the first step:

* **Q-target = r and TD-error = Q(s, a) − r** (the paper's two changes). There is no next
  state, so there is no bootstrapped term r + γ Q′(s′, π′(s′)).
* Therefore **the discount γ does nothing** (it would multiply a term that does not exist),
  **target networks do nothing** (TD3 keeps slow copies of actor and critics only to evaluate
  that bootstrapped term; nothing here would ever read them), and **target policy smoothing
  does nothing** (it is noise added to π′(s′) inside that same term). All three are left out.
* **Clipped double-Q still acts**, in its other place: there is no target to take the minimum
  in, but the actor maximises min(Q₁, Q₂)(s, π(s)), which keeps it from climbing the spurious
  peaks of one critic (the paper: "the minimum Q is taken as the final state-action value").
* **Delayed policy updates still act**: the actor steps once per ``policy_delay`` critic steps,
  so it climbs critics that have caught up with the data.
* **Exploration noise still acts**: Gaussian noise on the tanh output, clipped to the box
  (and uniform actions during the warm-up), is the only way the critics see other actions.

Batch sizes, learning rates and the rest are in :class:`~spinback.learning.config.TrainConfig`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import nn

from spinback.learning.config import TrainConfig
from spinback.learning.nets import build, count_parameters, mlp

__all__ = ["ACTION_SIZE", "Actor", "Agent", "Critic", "ReplayBuffer"]

ACTION_SIZE = 3
"""The action is the relative spin (ω_x, ω_y, ω_z), in units of the spin bound."""


# ----------------------------------------------------------------------------------------------
# Networks: three dense layers each (the paper's "3 layer dense" actor and critics)
# ----------------------------------------------------------------------------------------------


class Actor(nn.Module):
    """π(s) ∈ [−1, 1]³: state → hidden → hidden → 3, tanh-bounded."""

    def __init__(self, state_size: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.net = mlp([state_size, *hidden, ACTION_SIZE])

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        """(N, state_size) → (N, 3) in [−1, 1]."""
        return torch.tanh(self.net(state))


class Critic(nn.Module):
    """Q(s, a): (state, action) → hidden → hidden → 1, the expected reward of a in s."""

    def __init__(self, state_size: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.net = mlp([state_size + ACTION_SIZE, *hidden, 1])

    def forward(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """(N, state_size), (N, 3) → (N,)."""
        return self.net(torch.cat([state, action], dim=1)).squeeze(1)


@contextmanager
def _frozen(*modules: nn.Module) -> Iterator[None]:
    """Build the block's graph with ``modules``' parameters as constants (no weight gradients
    recorded), then let them train again: gradients still flow through the modules."""
    params = [p for m in modules for p in m.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


# ----------------------------------------------------------------------------------------------
# Replay buffer: (s, a, r) triples; no next state, no done flag (every episode ends at once)
# ----------------------------------------------------------------------------------------------


class ReplayBuffer:
    """A ring buffer of one-step transitions, float32, sampled uniformly with a numpy Generator."""

    def __init__(self, capacity: int, state_size: int) -> None:
        self.states = torch.zeros(capacity, state_size)
        self.actions = torch.zeros(capacity, ACTION_SIZE)
        self.rewards = torch.zeros(capacity)
        self.size = 0  # filled entries
        self.head = 0  # next entry to write

    @property
    def capacity(self) -> int:
        """Number of transitions it holds at most."""
        return int(self.rewards.shape[0])

    def add(self, states: torch.Tensor, actions: NDArray, rewards: NDArray) -> None:
        """Append N transitions (overwriting the oldest when full)."""
        n = int(states.shape[0])
        idx = (self.head + torch.arange(n)) % self.capacity
        self.states[idx] = states.float()
        self.actions[idx] = torch.as_tensor(actions, dtype=torch.float32)
        self.rewards[idx] = torch.as_tensor(rewards, dtype=torch.float32)
        self.head = int((self.head + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(
        self, n: int, rng: np.random.Generator
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """n transitions drawn uniformly with replacement: (states, actions, rewards)."""
        idx = torch.from_numpy(rng.integers(0, self.size, n))
        return self.states[idx], self.actions[idx], self.rewards[idx]

    def state_dict(self) -> dict[str, Any]:
        """Contents and write position (tensors and ints only, for ``torch.load(weights_only)``)."""
        k = self.size
        return {
            "states": self.states[:k].clone(),
            "actions": self.actions[:k].clone(),
            "rewards": self.rewards[:k].clone(),
            "head": self.head,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""
        k = int(state["rewards"].shape[0])
        if k > self.capacity or state["states"].shape[1] != self.states.shape[1]:
            raise ValueError("replay buffer state does not fit this buffer")
        self.states[:k] = state["states"]
        self.actions[:k] = state["actions"]
        self.rewards[:k] = state["rewards"]
        self.size, self.head = k, int(state["head"])


# ----------------------------------------------------------------------------------------------
# The agent
# ----------------------------------------------------------------------------------------------


class Agent:
    """Actor, twin critics and their Adam optimisers, with the one-step TD3 update.

    Args:
        state_size: size of the state (the encoder's LSTM state).
        config: hidden sizes, learning rate, betas, minibatch size, policy delay.
        generator: seeds the initial weights (nothing else in the agent draws from torch).
    """

    def __init__(self, state_size: int, config: TrainConfig, generator: torch.Generator) -> None:
        self.config = config
        self.actor = build(lambda: Actor(state_size, config.actor_hidden), generator)
        if config.encoder == "physics":
            # The physics actor corrects the fit's spin: it starts at no correction (π ≡ 0,
            # the fit itself) and learns to move away only where the rewards say so.
            last = self.actor.net[-1]
            assert isinstance(last, nn.Linear)
            with torch.no_grad():
                last.weight.zero_()
                last.bias.zero_()
        self.critic1 = build(lambda: Critic(state_size, config.critic_hidden), generator)
        self.critic2 = build(lambda: Critic(state_size, config.critic_hidden), generator)
        # Fused Adam: one kernel per step instead of one per tensor (a quarter less time per
        # update of these small networks, benchmarks/bench_learning.py).
        self.actor_optimizer = torch.optim.Adam(
            self.actor.parameters(), lr=config.lr, betas=config.betas, fused=True
        )
        self.critic_optimizer = torch.optim.Adam(
            [*self.critic1.parameters(), *self.critic2.parameters()],
            lr=config.lr,
            betas=config.betas,
            fused=True,
        )
        self.updates = 0  # critic steps taken (the actor steps on every policy_delay-th)

    def parameter_count(self) -> dict[str, int]:
        """Trainable scalars of the actor and of the two critics."""
        return {
            "actor": count_parameters(self.actor),
            "critics": count_parameters(self.critic1) + count_parameters(self.critic2),
        }

    @torch.no_grad()
    def act(self, states: torch.Tensor) -> NDArray[np.float64]:
        """Greedy actions π(s), (N, 3) in [−1, 1]."""
        return self.actor(states).double().numpy()

    def explore(
        self, states: torch.Tensor, noise: float, rng: np.random.Generator, *, uniform: bool
    ) -> NDArray[np.float64]:
        """Exploratory actions, (N, 3) in [−1, 1]: uniform in the box (warm-up), or π(s) plus
        Gaussian noise of std ``noise``, clipped to the box."""
        n = int(states.shape[0])
        if uniform:
            return rng.uniform(-1.0, 1.0, (n, ACTION_SIZE))
        return np.clip(self.act(states) + noise * rng.standard_normal((n, ACTION_SIZE)), -1.0, 1.0)

    def update(
        self,
        buffer: ReplayBuffer,
        rng: np.random.Generator,
        *,
        anchor: nn.Module | None = None,
        anchor_weight: float = 0.0,
    ) -> dict[str, float]:
        """One critic step on a replay minibatch, and an actor step every ``policy_delay``-th.

        Args:
            buffer: the replay buffer.
            rng: draws the minibatch.
            anchor: a fixed actor to stay near (fine-tuning: the pre-trained one), or None.
            anchor_weight: β of the actor's extra loss β·mean‖π(s) − π_anchor(s)‖² (the
                behaviour regulariser of TD3+BC, with the pre-trained actor as behaviour).

        Returns:
            ``critic_loss`` (the two critics' summed MSE) and, on actor steps, ``actor_q``
            (the mean of min(Q₁, Q₂) at the actor's actions).
        """
        states, actions, rewards = buffer.sample(self.config.batch_size, rng)

        # Critics: regress Q(s, a) on the reward itself (Q-target = r, TD-error = Q − r).
        critic_loss = F.mse_loss(self.critic1(states, actions), rewards) + F.mse_loss(
            self.critic2(states, actions), rewards
        )
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        self.updates += 1
        info = {"critic_loss": float(critic_loss.detach())}

        # Actor (delayed): ascend min(Q1, Q2) at its own action (clipped double-Q).
        if self.updates % self.config.policy_delay == 0:
            pi = self.actor(states)
            # The critics only pass the gradient on to π: their weights take none from this
            # loss, so backward skips their weight gradients (a quarter of the actor step;
            # the actor's gradient, and so every number, is the same).
            with _frozen(self.critic1, self.critic2):
                q = torch.minimum(self.critic1(states, pi), self.critic2(states, pi))
            actor_loss = -q.mean()
            if self.config.encoder == "physics" and self.config.actor_prior_weight > 0:
                # A Gaussian prior on the correction: the fit's spin (a = 0) is the MAP
                # estimate, and only a Q gradient stronger than the prior moves the actor.
                actor_loss = actor_loss + self.config.actor_prior_weight * (pi**2).sum(-1).mean()
            if anchor is not None and anchor_weight > 0:
                with torch.no_grad():
                    pi_anchor = anchor(states)
                actor_loss = actor_loss + anchor_weight * ((pi - pi_anchor) ** 2).sum(-1).mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_optimizer.step()
            info["actor_q"] = float(q.mean().detach())
        return info

    def state_dict(self) -> dict[str, Any]:
        """Weights, optimiser states and the update count (for checkpoints)."""
        return {
            "actor": self.actor.state_dict(),
            "critic1": self.critic1.state_dict(),
            "critic2": self.critic2.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.actor.load_state_dict(state["actor"])
        self.critic1.load_state_dict(state["critic1"])
        self.critic2.load_state_dict(state["critic2"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.updates = int(state["updates"])
