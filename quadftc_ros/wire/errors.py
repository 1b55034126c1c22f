"""The conversion error shared by the typed conversions (nodes/msgs/) and the codec."""

from __future__ import annotations

__all__ = ['MessageError']


class MessageError(ValueError):
    """A message that cannot be converted (wrong names, wrong sizes, NaN where not allowed)."""
