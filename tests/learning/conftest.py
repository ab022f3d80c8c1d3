"""Learning tests run torch on one thread (two spin-wait badly on shared cores)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from spinback.learning.nets import torch_threads


@pytest.fixture(autouse=True)
def _one_torch_thread() -> Iterator[None]:
    with torch_threads(1):
        yield
