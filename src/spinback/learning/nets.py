"""Small torch helpers shared by the encoder and the agent: dense stacks, seeded init, counts.

Initial weights never come from torch's global generator: modules are built on the ``meta``
device (no draws at all) and then filled by :func:`init_uniform_` from a
:class:`torch.Generator` that the caller seeds from the run's ``SeedSequence``. The
distributions are PyTorch's defaults (U(±1/√fan_in) for dense layers, U(±1/√hidden) for LSTM).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TypeVar

import torch
from torch import nn

__all__ = ["build", "count_parameters", "empty", "init_uniform_", "mlp", "torch_threads"]

M = TypeVar("M", bound=nn.Module)


def mlp(sizes: Sequence[int], activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """Dense layers ``sizes[0] → … → sizes[-1]`` with ``activation`` between them (none after).

    Build it inside :func:`build` so that it starts uninitialised on the meta device.
    """
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
        layers.append(nn.Linear(n_in, n_out))
        if i < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


def init_uniform_(module: M, generator: torch.Generator) -> M:
    """Fill every parameter of ``module`` with PyTorch's default uniform init, from ``generator``.

    Dense layers: weight and bias U(−1/√fan_in, 1/√fan_in). LSTM: all U(−1/√hidden, 1/√hidden).
    Parameters are visited in ``named_modules`` order, so the result depends only on the
    generator's state.
    """
    with torch.no_grad():
        for sub in module.modules():
            if isinstance(sub, nn.Linear):
                bound = 1.0 / math.sqrt(sub.in_features)
                tensors = [sub.weight] + ([sub.bias] if sub.bias is not None else [])
            elif isinstance(sub, nn.LSTM):
                bound = 1.0 / math.sqrt(sub.hidden_size)
                tensors = list(sub.parameters())
            else:
                if any(True for _ in sub.parameters(recurse=False)):
                    raise TypeError(f"no seeded init for {type(sub).__name__}")
                continue
            for t in tensors:
                t.uniform_(-bound, bound, generator=generator)
    return module


def empty(factory: Callable[[], M]) -> M:
    """``factory()`` built on the meta device (no RNG draws) and given zeroed CPU storage:
    for modules whose weights are loaded next (``load_state_dict``)."""
    with torch.device("meta"):
        module = factory()
    module = module.to_empty(device="cpu")
    with torch.no_grad():
        for t in (*module.parameters(), *module.buffers()):
            t.zero_()
    return module


def build(factory: Callable[[], M], generator: torch.Generator) -> M:
    """``factory()`` with seeded initial weights (:func:`init_uniform_`) and no global RNG draw.

    Buffers start at zero; a module that needs other initial buffer values sets them itself.
    """
    return init_uniform_(empty(factory), generator)


def count_parameters(module: nn.Module) -> int:
    """Number of trainable scalars of ``module``."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with torch on ``n`` threads, then restore the previous count.

    Needed around torch work that follows a compiled flight: numba's OpenMP layer resets the
    process-wide thread count that torch reads (see ``spinback.learning.train``).
    """
    previous = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)
