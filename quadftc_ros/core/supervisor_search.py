"""AELA supervisor's site search: an expanding square around where the wait for a site began."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ['search_pattern', 'SiteSearch']


def search_pattern(center, spacing: float, radius: float) -> list[np.ndarray]:
    """Corners of an expanding square spiral around ``center`` (x, y) [m, map].

    Legs of 1, 1, 2, 2, 3, 3, ... x ``spacing`` [m], turning left (east, north, west,
    south, ...), so that parallel legs are ``spacing`` apart and every point within
    ``radius`` [m] per axis of the centre is passed within spacing / 2 [m]. The spiral
    ends with the leg that would leave that square, cut at its edge.
    """
    if not (spacing > 0.0 and radius > 0.0 and math.isfinite(spacing)
            and math.isfinite(radius)):
        raise ValueError(f'need spacing > 0 and radius > 0, got {spacing}, {radius}')
    center = np.asarray(center, dtype=float)[:2]
    directions = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))
    corners = []
    point = center.copy()
    leg = 0
    while True:
        length = (leg // 2 + 1) * spacing
        step = np.array(directions[leg % 4]) * length
        target = point + step
        if np.max(np.abs(target - center)) > radius + 1e-9:
            corners.append(np.clip(target, center - radius, center + radius))
            return corners
        corners.append(target)
        point = target
        leg += 1


@dataclass
class SiteSearch:
    """The search for a landing site once ``site_wait`` gave none (one per landing).

    Attributes:
        center: where the wait began (x, y) [m, map]; t_start: when the search began [s].
        height: flight height of the search [m, map]; waypoints: the spiral's corners.
        leg: index of the corner flown to next; waited: the wait before it [s].

    """

    center: np.ndarray
    t_start: float
    height: float
    waypoints: list[np.ndarray]
    waited: float
    leg: int = 0
