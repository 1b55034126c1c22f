"""Lockstep input alignment for one node: compute step k only when its inputs for k are in.

The rule (docs/architecture.md, "Lockstep pipelining"): a node has one *primary* input (the
one that triggers computation, e.g. odom(k)) and *secondary* inputs, each expected at a fixed
step offset from the primary (e.g. rate_setpoint(k) -> offset 0, fdi_status(k-1) -> offset -1).
Step k fires when the primary for k and every secondary for k + offset have arrived. Liveness
without giving up determinism in the normal case: a pending step also fires, marked stale and
using the newest secondary at hand, when a newer primary arrives or after a wall-time timeout.
In realtime mode (``lockstep=False``) every primary fires at once with the newest secondaries.

Pure Python: the node passes step indices (from stamps) and monotonic wall times in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

__all__ = ['StepSync', 'ReadyStep', 'step_index']


def step_index(stamp_ns: int, period_s: float) -> int:
    """Step k of a stamp [ns] for the period Ts [s], in integer nanoseconds (exact)."""
    period_ns = int(round(period_s * 1e9))
    return (int(stamp_ns) + period_ns // 2) // period_ns


@dataclass
class ReadyStep:
    """One step ready to compute.

    Attributes:
        step: primary step index k.
        primary: the primary message/sample of step k.
        secondary: input name -> the value used (None if none ever arrived).
        stale: names of secondaries that were not the expected step (timeout/newer primary).

    """

    step: int
    primary: Any
    secondary: dict[str, Any]
    stale: list[str] = field(default_factory=list)


class StepSync:
    """Aligns one primary input stream with secondary streams by step index.

    Args:
        offsets: secondary name -> step offset relative to the primary (0 or negative
            usually; a secondary stamped k + offset is the one step k needs).
        lockstep: True waits for exact steps; False fires on every primary (realtime).
        timeout_s: wall seconds a pending primary waits before firing stale.
        optional_before: secondaries that may have no producer in the graph (fdi_status
            when FDI is off). Every secondary is required for step k exactly when
            k + offset >= k0, the first step this node computes (so the first steps never
            wait for inputs that cannot exist yet, and the rule does not depend on arrival
            order); an optional one is additionally skipped while ``source_present(name)``
            says it has no publisher.
        source_present: name -> whether the stream has a producer (a discovery query in
            the node); None means every producer is assumed present.
        max_buffer: per-stream message buffer (older steps are dropped).

    """

    def __init__(self, offsets: dict[str, int], *, lockstep: bool = True,
                 timeout_s: float = 0.25, optional_before: tuple[str, ...] = (),
                 source_present: Callable[[str], bool] | None = None,
                 max_buffer: int = 64) -> None:
        if timeout_s <= 0.0:
            raise ValueError(f'timeout_s must be > 0, got {timeout_s}')
        self._offsets = dict(offsets)
        self._lockstep = lockstep
        self._timeout_s = timeout_s
        self._optional_before = set(optional_before)
        self._source_present = source_present
        self._max_buffer = max_buffer
        self.reset()

    def set_timeout(self, timeout_s: float) -> None:
        """Change the wall time a pending primary waits before firing stale [s], > 0."""
        if timeout_s <= 0.0:
            raise ValueError(f'timeout_s must be > 0, got {timeout_s}')
        self._timeout_s = timeout_s

    def reset(self) -> None:
        """Forget every buffered input (after a sim reset)."""
        self._pending: dict[int, tuple[Any, float]] = {}
        self._secondary: dict[str, dict[int, Any]] = {name: {} for name in self._offsets}
        self._latest: dict[str, tuple[int, Any] | None] = {name: None for name in self._offsets}
        self._last_fired: int | None = None
        self._first_step: int | None = None
        self.stale_count = 0
        self.duplicate_count = 0

    def push_secondary(self, name: str, step: int, value: Any) -> None:
        """Store a secondary input stamped ``step``."""
        if name not in self._secondary:
            raise KeyError(f'unknown secondary input {name!r}')
        buffer = self._secondary[name]
        buffer[step] = value
        latest = self._latest[name]
        if latest is None or step >= latest[0]:
            self._latest[name] = (step, value)
        if len(buffer) > self._max_buffer:
            for old in sorted(buffer)[: len(buffer) - self._max_buffer]:
                del buffer[old]

    def push_primary(self, step: int, value: Any, wall_time: float) -> None:
        """Store the primary input of ``step`` (a repeat of an already-fired step is ignored)."""
        if (self._last_fired is not None and step <= self._last_fired) or step in self._pending:
            self.duplicate_count += 1
            return
        self._pending[step] = (value, wall_time)

    def _needed(self, name: str, step: int) -> bool:
        first = step if self._first_step is None else self._first_step
        if step + self._offsets[name] < first:
            return False  # stamped before this node's first step: it never comes
        if name in self._optional_before and self._latest[name] is None \
                and self._source_present is not None and not self._source_present(name):
            return False  # no producer in the graph (e.g. FDI switched off)
        return True

    def _complete(self, step: int) -> bool:
        return all(step + offset in self._secondary[name]
                   for name, offset in self._offsets.items() if self._needed(name, step))

    def _build(self, step: int, value: Any) -> ReadyStep:
        secondary: dict[str, Any] = {}
        stale: list[str] = []
        for name, offset in self._offsets.items():
            wanted = step + offset
            buffer = self._secondary[name]
            if wanted in buffer:
                secondary[name] = buffer[wanted]
                continue
            if not self._needed(name, step):
                # Not expected for this step: None, whatever happened to arrive (the
                # caller substitutes its start-up default; arrival order must not matter).
                secondary[name] = None
                continue
            # Newest value not from the future of this step; else the newest at all.
            older = [s for s in buffer if s <= wanted]
            if older:
                secondary[name] = buffer[max(older)]
            else:
                latest = self._latest[name]
                secondary[name] = latest[1] if latest else None
            stale.append(name)
        if stale:
            self.stale_count += 1
        return ReadyStep(step, value, secondary, stale)

    def poll(self, wall_time: float) -> list[ReadyStep]:
        """Return the steps that can be computed now, oldest first."""
        ready: list[ReadyStep] = []
        for step in sorted(self._pending):
            value, arrived = self._pending[step]
            timed_out = wall_time - arrived >= self._timeout_s
            if not self._lockstep or self._complete(step) or timed_out:
                ready.append(self._build(step, value))
                del self._pending[step]
                self._last_fired = step
                if self._first_step is None:
                    self._first_step = step
            else:
                break
        return ready
