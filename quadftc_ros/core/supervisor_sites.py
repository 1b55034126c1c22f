"""AELA supervisor's landing-site choice: camera frames -> tracked sites -> the site to land on.

What the supervisor knows of the ground comes only from here (never from the world model):
each frame through ``LandingSiteDetector`` into the ``SiteTracker``; the site in view, the
search's legs when there is none, the least bad site after the search, the last resort's
words, and the re-check of the chosen site during the descent (docs/aela.md, "No free
site"). The supervisor (core/supervisor.py) plans and changes mode on what this returns.
"""

from __future__ import annotations

import numpy as np

from quadftc_ros.core.landing_site import (
    CLASS_FREE,
    CLASS_OBSTACLE,
    CLASS_PERSON,
    CameraModel,
    LandingSiteConfig,
    LandingSiteDetector,
    SiteTracker,
)
from quadftc_ros.core.supervisor_modes import Event
from quadftc_ros.core.supervisor_search import SiteSearch, search_pattern

__all__ = ['SiteSelector']


class SiteSelector:
    """Landing-site perception and choice (one per supervisor; ``reset`` per episode).

    Args:
        config: the detector's and tracker's configuration (its ground_z is the ground
            plane the camera's rays are cut with).

    Attributes:
        detector, tracker: the perception sub-cores.
        last_frame: the latest analysed frame (None before the first).
        search: the site search under way (None before it starts).
        required: the clearances (obstacle, person) [m] the chosen site is watched against
            during the descent: None = the detector's own; a least bad site's are lower.

    """

    def __init__(self, config: LandingSiteConfig) -> None:
        self.config = config
        self.detector = LandingSiteDetector(config)
        self.tracker = SiteTracker(config)
        self.reset()

    def reset(self) -> None:
        """Every site and frame forgotten, no search."""
        self.tracker.reset()
        self.last_frame = None
        self.search: SiteSearch | None = None
        self.required: tuple[float, float] | None = None

    def analyse(self, t: float, position: np.ndarray, euler: np.ndarray, image,
                camera) -> str | None:
        """A mono8 frame taken at t [s] from ``position`` [m, map] with ``euler`` [rad].

        ``camera``: a CameraModel, or a dict for ``CameraModel.from_k``. Returns why the
        frame was rejected ('image rejected: ...', for the log), or None.
        """
        if isinstance(camera, dict):
            camera = CameraModel.from_k(**camera)
        try:
            frame = self.detector.analyse(image, camera, position, euler, t)
        except ValueError as err:
            return f'image rejected: {err}'
        self.last_frame = frame
        self.tracker.update(frame, position[:2])
        return None

    def best(self, position: np.ndarray, radius: float | None = None) -> np.ndarray | None:
        """The tracker's chosen site [m, map], if any (and within ``radius`` [m] if given)."""
        chosen = self.tracker.chosen
        if chosen is None:
            return None
        if radius is not None and np.hypot(*(chosen.position[:2] - position[:2])) > radius:
            return None
        return chosen.position

    def below_is_unsafe(self, position: np.ndarray) -> bool:
        """The latest frame shows the ground under ``position`` unsafe."""
        return self.last_frame is not None and self.last_frame.is_safe(
            position[:2]) is False

    def in_view(self, position: np.ndarray) -> np.ndarray | None:
        """The site to land on now, unless the latest frame shows it unsafe."""
        site = self.best(position)
        if site is not None and self.last_frame is not None and self.last_frame.is_safe(
                site[:2]) is False:
            site = None  # the tracker has not caught up with what this frame shows
        return site

    def chosen_fields(self, t: float, site: np.ndarray, position: np.ndarray) -> dict:
        """SITE_CHOSEN's reason fields for ``site`` seen from ``position`` at t [s]."""
        search = self.search
        found = '' if search is None else f' (found after {t - search.t_start:.1f} s of search)'
        return dict(x=site[0], y=site[1], clearance=self.tracker.chosen.clearance,
                    distance=float(np.hypot(*(site[:2] - position[:2]))), found=found)

    def start_search(self, t: float, position: np.ndarray, waited: float, height: float,
                     spacing: float, radius: float) -> None:
        """Start the search around ``position`` [m, map] at t [s], flown at ``height``.

        ``waited``: the wait without a site before it [s]; legs ``spacing`` [m] apart
        within ``radius`` [m] per axis (``search_pattern``).
        """
        corners = search_pattern(position[:2], spacing, radius)
        self.search = SiteSearch(position[:2].copy(), t, height, corners, waited)

    def next_leg(self) -> tuple[float, float, float] | None:
        """The search's next corner (x, y, height) [m, map], or None once all are flown."""
        search = self.search
        if search.leg >= len(search.waypoints):
            return None
        x, y = search.waypoints[search.leg]
        search.leg += 1
        return x, y, search.height

    def after_search(self, t: float, position: np.ndarray, waited: float
                     ) -> tuple[Event, np.ndarray, dict, tuple[float, float] | None]:
        """No free site by now: the least bad site seen, or (none) in place, last resort.

        Returns:
            (LEAST_BAD_SITE or NO_LANDABLE_GROUND, the site [m, map], the reason's fields,
            the clearances to watch it against (None: the detector's)).

        """
        search = self.search
        looked = waited if search is None else search.waited + t - search.t_start
        where = ('' if search is None else
                 f' ({search.leg} of {len(search.waypoints)} search legs around '
                 f'({search.center[0]:.1f}, {search.center[1]:.1f}))')
        fallback = self._least_bad()
        if fallback is not None:
            site = fallback.position
            return Event.LEAST_BAD_SITE, site, dict(
                looked=looked, where=where, x=site[0], y=site[1], clearance=fallback.clearance,
                required=self.detector.config.required_clearance,
                distance=float(np.hypot(*(site[:2] - position[:2])))), (
                    self.detector.config.fallback_required)
        return Event.NO_LANDABLE_GROUND, position[:2], dict(
            looked=looked, where=where, status=self.tracker.last_status,
            below=self._below_text(position)), None

    def _least_bad(self):
        """The tracker's least bad site, unless the latest frame shows it worse."""
        fallback = self.tracker.fallback
        if fallback is None:
            return None
        if self.last_frame is not None and self.last_frame.is_safe(
                fallback.position[:2], self.detector.config.fallback_required) is False:
            return None
        return fallback

    def _below_text(self, position: np.ndarray) -> str:
        """What the latest frame shows under ``position``, for the last resort's reason."""
        frame = self.last_frame
        if frame is None:
            return ' (no camera frame)'
        cls = frame.observed_class(position[:2])
        return {CLASS_FREE: ' (free ground, too little of it)',
                CLASS_OBSTACLE: ' over an obstacle', CLASS_PERSON: ' over a person'}.get(
                    cls, ' (ground below not seen)')

    def recheck(self, t: float, site: np.ndarray, *, low: bool, judge: bool
                ) -> tuple[bool, np.ndarray | None]:
        """During the descent: whether the chosen site is seen blocked in this step's frame.

        Args:
            t: sim time [s]: only a frame of this step is judged.
            site: the chosen site [m, map].
            low: the vehicle is low: the tracker keeps its site (no switching).
            judge: False: only the lock is updated (a mission's landing).

        Returns:
            (blocked, the alternative to move to or None: hold for a new site).

        """
        self.tracker.lock(low)
        frame = self.last_frame
        if not judge or frame is None or frame.t != t:
            return False, None
        if frame.is_safe(site[:2], self.required) is not False:
            return False, None
        alternative = self.tracker.chosen
        if alternative is not None and np.hypot(*(alternative.position[:2] - site[:2])) > (
                self.config.associate_radius) and frame.is_safe(
                    alternative.position[:2]) is not False:
            return True, alternative.position
        return True, None
