"""Seeded transport faults of one message link: drop, delay by whole steps, or duplicate.

A model of what a busy machine does to the per-step topics of the node graph in realtime
mode (docs/fdi.md, "Timing faults"): each message sent through a :class:`TransportChannel`
is, with probability ``probability``, dropped, delivered 1..``max_delay_steps`` steps late,
or delivered twice (the copy 0..``max_delay_steps`` steps after the original); otherwise it
is delivered at once. Messages are not kept in order: a delayed one arrives after newer
ones (what a reader that keeps only the newest sample, or a transport without ordering,
shows). Times are integer ticks; ``ticks_per_step`` of them make one step Ts, so a loop can
order the stages of one step by the tick they run at.

Every channel draws from its own ``np.random.Generator``, three uniforms per message
whatever happens to it, so the faults of a channel depend on its seed and on how many
messages went through it, not on the other channels.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ['TransportFaultConfig', 'TransportChannel', 'Delivery', 'FAULT_KINDS']

#: What can happen to a message, in the order of ``TransportFaultConfig.weights``.
FAULT_KINDS = ('drop', 'delay', 'duplicate')


@dataclass(frozen=True)
class TransportFaultConfig:
    """Fault probabilities of a link.

    Attributes:
        probability: chance that a message is hit by a fault [-], in [0, 1].
        weights: relative odds of (drop, delay, duplicate) for a hit message (>= 0, not all
            zero).
        max_delay_steps: a delay (and a duplicate's extra delay) is uniform over
            1..max_delay_steps (0..max_delay_steps for a duplicate) steps [-].

    """

    probability: float = 0.0
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    max_delay_steps: int = 3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.probability) and 0.0 <= self.probability <= 1.0):
            raise ValueError(f'probability must be in [0, 1], got {self.probability}')
        weights = tuple(float(w) for w in self.weights)
        if len(weights) != 3 or not all(math.isfinite(w) and w >= 0.0 for w in weights) \
                or sum(weights) <= 0.0:
            raise ValueError(f'weights must be 3 finite numbers >= 0, not all 0, got '
                             f'{self.weights}')
        object.__setattr__(self, 'weights', weights)
        if int(self.max_delay_steps) != self.max_delay_steps or self.max_delay_steps < 1:
            raise ValueError(f'max_delay_steps must be an integer >= 1, got '
                             f'{self.max_delay_steps}')


@dataclass(frozen=True)
class Delivery:
    """One message handed to the reader.

    Attributes:
        due: tick it became available; sent: tick it was sent; index: its send order on
            the channel (a duplicate has the original's); message: the payload.

    """

    due: int
    sent: int
    index: int
    message: Any


class TransportChannel:
    """One link (one topic to one reader) with seeded transport faults.

    Args:
        config: fault probabilities.
        rng: the channel's own generator (seed it per link).
        ticks_per_step: ticks in one step Ts (>= 1).

    """

    def __init__(self, config: TransportFaultConfig, rng: np.random.Generator, *,
                 ticks_per_step: int = 1) -> None:
        if int(ticks_per_step) != ticks_per_step or ticks_per_step < 1:
            raise ValueError(f'ticks_per_step must be an integer >= 1, got {ticks_per_step}')
        self._config = config
        self._rng = rng
        self._ticks = int(ticks_per_step)
        cumulative = np.cumsum(config.weights)
        self._bounds = cumulative / cumulative[-1]
        self._queue: list[tuple[int, int, int, int, Any]] = []
        self._sent = 0
        self._copies = 0
        self.counts = {'sent': 0, 'drop': 0, 'delay': 0, 'duplicate': 0}

    def send(self, tick: int, message: Any) -> str:
        """Send ``message`` at ``tick``; returns what happened ('ok' or a FAULT_KINDS entry)."""
        hit, pick, size = self._rng.random(3)
        index = self._sent
        self._sent += 1
        self.counts['sent'] += 1
        cfg = self._config
        kind = 'ok'
        if hit < cfg.probability:
            kind = FAULT_KINDS[int(np.searchsorted(self._bounds, pick, side='right'))]
            self.counts[kind] += 1
        if kind == 'drop':
            return kind
        delay = 1 + int(size * cfg.max_delay_steps) if kind == 'delay' else 0
        self._push(tick + delay * self._ticks, tick, index, message)
        if kind == 'duplicate':
            extra = int(size * (cfg.max_delay_steps + 1))
            self._push(tick + extra * self._ticks, tick, index, message)
        return kind

    def _push(self, due: int, sent: int, index: int, message: Any) -> None:
        self._copies += 1  # tie-breaker: copies never compare their payloads
        heapq.heappush(self._queue, (due, sent, index, self._copies, message))

    def receive(self, tick: int) -> list[Delivery]:
        """Every message due at or before ``tick`` not handed out yet, oldest due first."""
        out = []
        while self._queue and self._queue[0][0] <= tick:
            due, sent, index, _, message = heapq.heappop(self._queue)
            out.append(Delivery(due, sent, index, message))
        return out

    @property
    def pending(self) -> int:
        """Messages sent and not received yet (delayed or not yet due)."""
        return len(self._queue)
