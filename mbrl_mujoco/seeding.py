"""Per-seed random streams: everything random in a run draws from its own seed's streams, never from global state.

Seed k's streams are spawned from `np.random.SeedSequence(k)` alone, so seed k's results never depend on which
other seeds run beside it. Each purpose gets its own child stream, so that drawing more of one thing (say, a larger
N in the planner) does not shift another (the simulator's resets).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

STREAMS = ("reset", "coin", "candidates", "planner", "model")
"""Child streams of every seed, in spawn order (appending a new purpose at the end keeps the others unchanged)."""


def _torch_generator(seq: np.random.SeedSequence, device: torch.device) -> torch.Generator:
    generator = torch.Generator(device=device)
    generator.manual_seed(int(seq.generate_state(1, np.uint64)[0]))
    return generator


@dataclass(frozen=True)
class SeedStreams:
    """The random streams of one seed.

    - `reset`: simulator initial states (numpy, host);
    - `coin`: the ε-greedy exploration coin (numpy, host);
    - `candidates`: exploration candidate actions and the random first episode's actions (torch, on `device`);
    - `planner`: random-shooting action sequences (torch, on `device`);
    - `model`: the model's initialisation, minibatch order and dropout masks (torch, on `device`).
    """

    seed: int
    reset: np.random.Generator
    coin: np.random.Generator
    candidates: torch.Generator
    planner: torch.Generator
    model: torch.Generator

    @classmethod
    def from_seed(cls, seed: int, device: torch.device | str = "cpu") -> SeedStreams:
        device = torch.device(device)
        reset, coin, candidates, planner, model = np.random.SeedSequence(seed).spawn(len(STREAMS))
        return cls(
            seed=seed,
            reset=np.random.default_rng(reset),
            coin=np.random.default_rng(coin),
            candidates=_torch_generator(candidates, device),
            planner=_torch_generator(planner, device),
            model=_torch_generator(model, device),
        )


def seed_streams(seeds: tuple[int, ...] | list[int], device: torch.device | str = "cpu") -> list[SeedStreams]:
    """One `SeedStreams` per seed, in order."""
    return [SeedStreams.from_seed(int(s), device) for s in seeds]


def uniform(
    generators: list[torch.Generator],
    shape: tuple[int, ...],
    low: torch.Tensor,
    high: torch.Tensor,
) -> torch.Tensor:
    """Samples `(S × *shape)` uniform in the box [low, high] (the last axis of `shape` is the box's), row k from
    `generators[k]`. The one loop over seeds of every draw in the loop; the rest is batched."""
    u = torch.empty(len(generators), *shape, device=low.device, dtype=low.dtype)
    for row, g in zip(u, generators):
        torch.rand(shape, generator=g, out=row)
    return u.mul_(high - low).add_(low)  # low + (high − low) · u, in place
