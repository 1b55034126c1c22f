"""Landing-site detection from a downward camera (paper Section 2, Fig. 1: AELA).

The paper defines the most immediate landing zone as "the area that is free from obstacles
and closest to the centre of the image". This module makes that definition computable:

1. classify the mono8 image into ground / obstacle / person (intensity bands, after a
   median filter against pixel noise);
2. back-project a metric ground grid around the vehicle into the image through the pinhole
   intrinsics and the *estimated* pose (so tilt and altitude are accounted for), giving a
   per-cell class; cells the camera does not see are "unknown" and count as obstacles;
3. clearance = Euclidean distance transform of the free cells [m] (scipy.ndimage), one for
   obstacles + unknown and one for people (who get a larger stand-off);
4. safe cells: clearance >= vehicle radius + margin (and >= radius + person margin from
   people); connected safe areas are labelled and each yields one candidate, its safe cell
   closest to the reference point (the ground point under the image centre), with a small
   bonus for clearance beyond the minimum so the site is not on the very edge;
5. candidates are kept across frames by ``SiteTracker`` (association, hit counts, removal
   when a re-observed site is no longer safe);
6. when nothing is safe, the least bad cell: the one with the most clearance among those
   where the vehicle still fits on free ground (clearance >= radius + ``fallback_margin``)
   with the full stand-off from people (``FrameAnalysis.fallback``, kept across frames
   as ``SiteTracker.fallback``): the supervisor's choice after a search found nothing.

Camera frame (ROS optical convention): z along the optical axis, x to image right, y to
image down. Mounting: looking straight down, image top towards body +x (front), so
camera x = body -y, camera y = body -x, camera z = body -z (``DEFAULT_BODY_FROM_CAMERA``).
Ground is the plane z = ``ground_z`` [m, map].

Size: over ~500 lines: the camera model, per-frame detection and the tracker over frames
are the one pipeline of AELA site selection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from quadftc_ros.core.frames import rotation_matrix_from_euler

__all__ = ['CameraModel', 'LandingSiteConfig', 'SiteCandidate', 'FrameAnalysis',
           'LandingSiteDetector', 'SiteTrack', 'SiteTracker', 'DEFAULT_BODY_FROM_CAMERA',
           'CLASS_FREE', 'CLASS_OBSTACLE', 'CLASS_PERSON', 'CLASS_UNKNOWN', 'median3']

CLASS_FREE = 0
CLASS_OBSTACLE = 1
CLASS_PERSON = 2
CLASS_UNKNOWN = 3

#: Columns are the camera axes (x right, y down, z optical) expressed in base_link FLU.
DEFAULT_BODY_FROM_CAMERA = np.array([
    [0.0, -1.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 0.0, -1.0],
])


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics (sensor_msgs/CameraInfo K) and mounting.

    Attributes:
        width, height: image size [px].
        fx, fy: focal lengths [px]; cx, cy: principal point [px].
        body_from_camera: 3x3 rotation, camera optical axes -> base_link FLU.
        offset: camera centre in base_link [m].

    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    body_from_camera: np.ndarray = field(default_factory=lambda: DEFAULT_BODY_FROM_CAMERA.copy())
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def from_k(cls, width: int, height: int, k, **kwargs) -> CameraModel:
        """From the row-major 3x3 intrinsic matrix K of sensor_msgs/CameraInfo."""
        k = np.asarray(k, dtype=float).reshape(3, 3)
        return cls(int(width), int(height), float(k[0, 0]), float(k[1, 1]), float(k[0, 2]),
                   float(k[1, 2]), **kwargs)

    def validate(self) -> None:
        """Raise ValueError on meaningless intrinsics."""
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f'camera size must be > 0, got {self.width}x{self.height}')
        for name in ('fx', 'fy', 'cx', 'cy'):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f'camera {name} is not finite')
        if self.fx <= 0.0 or self.fy <= 0.0:
            raise ValueError('camera focal lengths must be > 0')


@dataclass(frozen=True)
class LandingSiteConfig:
    """Detector and tracker parameters.

    Attributes:
        vehicle_radius: footprint radius [m] (airframe body_radius).
        margin: extra clearance to obstacles and the image edge [m].
        person_margin: extra clearance to people [m] (replaces ``margin`` for people).
        free_band: (lo, hi) grey levels of free ground, lo <= v < hi [0-255].
        person_band: (lo, hi) grey levels of people; every other level is an obstacle
            (including the black beyond the world's ground extent). Defaults follow
            docs/simulator.md: ground 150 +- 10 texture, obstacles 60, people 230, noise 4.
        median_size: median filter size [px] against pixel noise (1 = off).
        cell_size_min: finest ground-grid resolution [m].
        grid_cells_max: ground grid size cap per axis [cells].
        ground_z: ground plane height [m, map].
        clearance_bonus_weight: cost reduction per metre of clearance beyond the minimum [-].
        clearance_bonus_cap: clearance beyond the minimum that still earns a bonus [m].
        min_altitude: below this height above ground no frame is analysed [m].
        max_candidates: candidates kept per frame.
        associate_radius: a candidate within this of a track updates it [m].
        min_hits: observations before a track may be chosen.
        max_age: a track not seen for this long is dropped [s].
        switch_margin: a new best must beat the chosen site's cost by this much [m].
        fallback_margin: a least bad cell needs at least vehicle_radius + this clearance
            from obstacles and unknown ground [m] (people keep their full stand-off).

    """

    vehicle_radius: float = 0.35
    margin: float = 0.5
    person_margin: float = 2.0
    free_band: tuple[int, int] = (110, 195)
    person_band: tuple[int, int] = (195, 256)
    median_size: int = 3
    cell_size_min: float = 0.05
    grid_cells_max: int = 240
    ground_z: float = 0.0
    clearance_bonus_weight: float = 0.5
    clearance_bonus_cap: float = 0.5
    min_altitude: float = 1.0
    max_candidates: int = 5
    associate_radius: float = 1.0
    min_hits: int = 2
    max_age: float = 30.0
    switch_margin: float = 1.0
    fallback_margin: float = 0.15

    @property
    def required_clearance(self) -> float:
        """Clearance a site needs from obstacles and unknown ground [m]."""
        return self.vehicle_radius + self.margin

    @property
    def required_person_clearance(self) -> float:
        """Clearance a site needs from people [m]."""
        return self.vehicle_radius + self.person_margin

    @property
    def fallback_required(self) -> tuple[float, float]:
        """(obstacle, person) clearance a least bad cell needs [m]."""
        return self.vehicle_radius + self.fallback_margin, self.required_person_clearance

    def validate(self) -> None:
        """Raise ValueError on an inconsistent configuration."""
        if not (self.vehicle_radius > 0.0 and self.margin >= 0.0 and self.person_margin >= 0.0):
            raise ValueError('vehicle_radius must be > 0 and margins >= 0')
        (f_lo, f_hi), (p_lo, p_hi) = self.free_band, self.person_band
        if not (0 <= f_lo < f_hi <= 256 and 0 <= p_lo < p_hi <= 256):
            raise ValueError('grey-level bands need 0 <= lo < hi <= 256')
        if f_lo < p_hi and p_lo < f_hi:
            raise ValueError(f'free_band {self.free_band} overlaps person_band '
                             f'{self.person_band}')
        if self.median_size < 1 or self.grid_cells_max < 16 or self.cell_size_min <= 0.0:
            raise ValueError('median_size >= 1, grid_cells_max >= 16, cell_size_min > 0')
        if self.min_hits < 1 or self.max_candidates < 1:
            raise ValueError('min_hits and max_candidates must be >= 1')
        if not 0.0 <= self.fallback_margin <= self.margin:
            raise ValueError(f'need 0 <= fallback_margin <= margin ({self.margin}), got '
                             f'{self.fallback_margin}')


@dataclass
class SiteCandidate:
    """One landing-site candidate from one frame.

    Attributes:
        position: site centre on the ground [m, map].
        clearance: distance to the nearest obstacle / unknown cell [m].
        person_clearance: distance to the nearest person [m] (inf if none seen).
        distance: horizontal distance to the frame's reference point [m].
        cost: ranking cost [m] (distance minus the clearance bonus; lower is better).
        area: safe area of its connected region [m^2].

    """

    position: np.ndarray
    clearance: float
    person_clearance: float
    distance: float
    cost: float
    area: float


@dataclass
class FrameAnalysis:
    """Everything computed from one image (kept for validation of tracked sites).

    Attributes:
        t: sim time of the frame [s].
        origin: map (x, y) of grid cell [0, 0]'s centre [m]; cell_size [m].
        classes: per-cell class (CLASS_*), rows along +y, columns along +x.
        clearance, person_clearance: per-cell distance transforms [m].
        safe: per-cell landing-safe mask.
        reference: ground point under the image centre [m, map].
        candidates: best first; empty when nothing is free (``status`` says why).
        status: 'ok', 'no_free_area', 'too_low' or 'not_looking_down'.
        seen_obstacle_clearance: distance to seen obstacles or people only [m].
        required: (obstacle, person) clearance requirements [m].
        fallback: when nothing is safe, the least bad cell (LandingSiteConfig
            .fallback_margin), or None.

    """

    t: float
    origin: np.ndarray
    cell_size: float
    classes: np.ndarray
    clearance: np.ndarray
    person_clearance: np.ndarray
    safe: np.ndarray
    reference: np.ndarray
    candidates: list[SiteCandidate]
    status: str
    seen_obstacle_clearance: np.ndarray | None = None
    required: tuple[float, float] = (0.0, 0.0)
    fallback: SiteCandidate | None = None

    def cell_of(self, xy) -> tuple[int, int] | None:
        """(row, col) of the cell containing map point xy, or None outside the grid."""
        col = int(round((float(xy[0]) - self.origin[0]) / self.cell_size))
        row = int(round((float(xy[1]) - self.origin[1]) / self.cell_size))
        if 0 <= row < self.safe.shape[0] and 0 <= col < self.safe.shape[1]:
            return row, col
        return None

    def observed_class(self, xy) -> int:
        """Class of the ground at map point xy (CLASS_UNKNOWN outside the view)."""
        cell = self.cell_of(xy)
        return CLASS_UNKNOWN if cell is None else int(self.classes[cell])

    def is_safe(self, xy, required: tuple[float, float] | None = None) -> bool | None:
        """True/False if the point is in view, None when the view cannot tell.

        A point that fails the clearance test only because its surroundings run outside the
        view (unknown cells) is None, not False: a site chosen earlier from a better view is
        only dropped when an obstacle or a person is actually seen too close to it.
        ``required``: (obstacle, person) clearances [m] instead of the frame's (a least bad
        site is watched against ``LandingSiteConfig.fallback_required``).
        """
        cell = self.cell_of(xy)
        if cell is None or self.classes[cell] == CLASS_UNKNOWN:
            return None
        if required is None:
            required = self.required
            if self.safe[cell]:
                return True
        elif (self.clearance[cell] >= required[0]
              and self.person_clearance[cell] >= required[1]):
            return True
        if self.seen_obstacle_clearance is None:
            return False
        if (self.seen_obstacle_clearance[cell] < required[0]
                or self.person_clearance[cell] < required[1]):
            return False
        return None


#: Compare-exchange pairs of a sorting network that leaves the median of nine values in
#: position 4 (19 exchanges; a known optimal network for the median of 9, written out here).
_MEDIAN9_NETWORK = ((1, 2), (4, 5), (7, 8), (0, 1), (3, 4), (6, 7), (1, 2), (4, 5), (7, 8),
                    (0, 3), (5, 8), (4, 7), (3, 6), (1, 4), (2, 5), (4, 7), (4, 2), (6, 4),
                    (4, 2))


def median3(image: np.ndarray) -> np.ndarray:
    """3 x 3 median filter with border pixels repeated, about 30 times faster than scipy.

    The same pixels as ``ndimage.median_filter(image, 3, mode='nearest')`` to the bit: the
    nine shifted views of the padded image go through a median-of-9 sorting network of
    elementwise min/max, which picks one of the nine values per pixel exactly as a sort
    would (test/core/test_landing_site.py compares it with scipy).
    """
    image = np.asarray(image)
    padded = np.pad(image, 1, mode='edge')
    rows, cols = image.shape
    values = [padded[i:i + rows, j:j + cols] for i in range(3) for j in range(3)]
    for a, b in _MEDIAN9_NETWORK:
        values[a], values[b] = np.minimum(values[a], values[b]), np.maximum(values[a], values[b])
    return np.ascontiguousarray(values[4])


class LandingSiteDetector:
    """Image -> landing-site candidates in map coordinates (stateless per frame)."""

    def __init__(self, config: LandingSiteConfig):
        config.validate()
        self.config = config

    def classify(self, image: np.ndarray) -> np.ndarray:
        """mono8 image (H x W uint8) -> per-pixel class (CLASS_FREE/OBSTACLE/PERSON)."""
        image = np.asarray(image)
        if image.ndim != 2:
            raise ValueError(f'expected a mono8 image (H x W), got shape {image.shape}')
        if self.config.median_size == 3:
            image = median3(image)  # the default: 0.2 ms instead of scipy's 6 ms, same pixels
        elif self.config.median_size > 1:
            image = ndimage.median_filter(image, size=self.config.median_size, mode='nearest')
        (f_lo, f_hi), (p_lo, p_hi) = self.config.free_band, self.config.person_band
        classes = np.full(image.shape, CLASS_OBSTACLE, dtype=np.uint8)
        classes[(image >= f_lo) & (image < f_hi)] = CLASS_FREE
        classes[(image >= p_lo) & (image < p_hi)] = CLASS_PERSON
        return classes

    def analyse(self, image: np.ndarray, camera: CameraModel, position, euler,
                t: float = 0.0) -> FrameAnalysis:
        """One frame -> FrameAnalysis.

        Args:
            image: mono8 image, H x W uint8 (row 0 = image top).
            camera: intrinsics and mounting (must match the image size).
            position: estimated vehicle position [m, map].
            euler: estimated (roll, pitch, yaw) [rad], ZYX.
            t: sim time of the frame [s].

        Raises:
            ValueError: wrong image size, non-finite pose or bad intrinsics (nothing changes).

        """
        camera.validate()
        image = np.asarray(image)
        if image.shape != (camera.height, camera.width):
            raise ValueError(f'image shape {image.shape} does not match camera '
                             f'{camera.height}x{camera.width}')
        position = np.asarray(position, dtype=float)
        euler = np.asarray(euler, dtype=float)
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(euler))):
            raise ValueError('vehicle pose is not finite')
        cfg = self.config
        r_map_cam = rotation_matrix_from_euler(*euler) @ camera.body_from_camera
        cam_pos = position + rotation_matrix_from_euler(*euler) @ camera.offset
        height = cam_pos[2] - cfg.ground_z
        reference = self._ground_hit(cam_pos, r_map_cam @ np.array([
            0.0, 0.0, 1.0]))
        empty = np.zeros((1, 1))
        if height < cfg.min_altitude or reference is None:
            status = 'too_low' if height < cfg.min_altitude else 'not_looking_down'
            return FrameAnalysis(t, position[:2].copy(), 1.0, np.full((1, 1), CLASS_UNKNOWN),
                                 empty, empty, empty.astype(bool),
                                 position.copy() if reference is None else reference, [],
                                 status)
        # Ground footprint of the image: the four corner rays, clipped to a sane range.
        w, h = camera.width - 0.5, camera.height - 0.5
        corners = [(-0.5, -0.5), (w, -0.5), (-0.5, h), (w, h)]
        hits = []
        for u, v in corners:
            ray = r_map_cam @ np.array([(u - camera.cx) / camera.fx,
                                        (v - camera.cy) / camera.fy, 1.0])
            hit = self._ground_hit(cam_pos, ray)
            hits.append(hit[:2] if hit is not None else None)
        reach = 4.0 * height  # beyond ~76 deg off-nadir the ground is not worth mapping
        pts = [h if h is not None and np.linalg.norm(h - cam_pos[:2]) < reach
               else None for h in hits]
        if any(p is None for p in pts):
            lo_xy, hi_xy = cam_pos[:2] - reach, cam_pos[:2] + reach
        else:
            stack = np.array(pts)
            lo_xy, hi_xy = stack.min(axis=0), stack.max(axis=0)
        cell = max(cfg.cell_size_min, float(np.max(hi_xy - lo_xy)) / cfg.grid_cells_max)
        n_x = int(math.ceil((hi_xy[0] - lo_xy[0]) / cell)) + 1
        n_y = int(math.ceil((hi_xy[1] - lo_xy[1]) / cell)) + 1
        origin = lo_xy.copy()
        xs = origin[0] + cell * np.arange(n_x)
        ys = origin[1] + cell * np.arange(n_y)
        gx, gy = np.meshgrid(xs, ys)  # rows along y, columns along x
        # Ground point -> camera frame -> pixel (pinhole).
        rel = np.stack([gx - cam_pos[0], gy - cam_pos[1],
                        np.full_like(gx, cfg.ground_z - cam_pos[2])], axis=-1)
        p_cam = rel @ r_map_cam  # row-vector form of R^T rel
        z_cam = p_cam[..., 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            u = camera.fx * p_cam[..., 0] / z_cam + camera.cx
            v = camera.fy * p_cam[..., 1] / z_cam + camera.cy
        # Pixel centres are at integer (u, v) (cx = (width - 1) / 2 in docs/simulator.md).
        visible = (z_cam > 1e-6) & (u >= -0.5) & (u < camera.width - 0.5) & (v >= -0.5) & (
            v < camera.height - 0.5)
        pixel_classes = self.classify(image)
        classes = np.full(gx.shape, CLASS_UNKNOWN, dtype=np.uint8)
        ui = np.clip(np.floor(u[visible] + 0.5).astype(int), 0, camera.width - 1)
        vi = np.clip(np.floor(v[visible] + 0.5).astype(int), 0, camera.height - 1)
        classes[visible] = pixel_classes[vi, ui]
        # Distance transforms [m]: pad with one ring of unknown so the grid's own edge
        # counts as "not seen" too.
        blocked = np.pad(classes != CLASS_FREE, 1, constant_values=True)
        clearance = ndimage.distance_transform_edt(~blocked, sampling=cell)[1:-1, 1:-1]
        seen_obstacle = np.pad((classes == CLASS_OBSTACLE) | (classes == CLASS_PERSON), 1,
                               constant_values=False)
        seen_clear = (ndimage.distance_transform_edt(~seen_obstacle, sampling=cell)[1:-1, 1:-1]
                      if seen_obstacle.any() else np.full(gx.shape, np.inf))
        persons = classes == CLASS_PERSON
        person_clear = (ndimage.distance_transform_edt(~persons, sampling=cell)
                        if persons.any() else np.full(gx.shape, np.inf))
        safe = (clearance >= cfg.required_clearance) & (
            person_clear >= cfg.required_person_clearance)
        candidates = self._candidates(safe, clearance, person_clear, gx, gy, reference, cell)
        # Only when nothing is safe (it costs a pass over the grid, and is not needed then).
        fallback = None if candidates else self._fallback(clearance, person_clear, gx, gy,
                                                         reference, cell)
        return FrameAnalysis(t, origin, cell, classes, clearance, person_clear, safe,
                             reference, candidates, 'ok' if candidates else 'no_free_area',
                             seen_clear, (cfg.required_clearance, cfg.required_person_clearance),
                             fallback)

    def _fallback(self, clearance, person_clear, gx, gy, reference,
                  cell: float) -> SiteCandidate | None:
        """The least bad cell: most obstacle clearance where the vehicle still fits."""
        need_obstacle, need_person = self.config.fallback_required
        fits = (clearance >= need_obstacle) & (person_clear >= need_person)
        if not fits.any():
            return None
        distance = np.hypot(gx - reference[0], gy - reference[1])
        # Most clearance first; among equals (the grid's steps) the nearest.
        score = np.where(fits, clearance - 1e-3 * distance, -np.inf)
        row, col = np.unravel_index(int(np.argmax(score)), score.shape)
        return SiteCandidate(position=np.array([gx[row, col], gy[row, col],
                                                self.config.ground_z]),
                             clearance=float(clearance[row, col]),
                             person_clearance=float(person_clear[row, col]),
                             distance=float(distance[row, col]), cost=float(-score[row, col]),
                             area=float(fits.sum()) * cell * cell)

    def _ground_hit(self, origin: np.ndarray, ray: np.ndarray) -> np.ndarray | None:
        """Where a ray from ``origin`` meets the ground plane, or None if it never does."""
        if ray[2] > -1e-6:
            return None
        s = (self.config.ground_z - origin[2]) / ray[2]
        return origin + s * ray

    def _candidates(self, safe, clearance, person_clear, gx, gy, reference,
                    cell) -> list[SiteCandidate]:
        """One candidate per connected safe area: its best cell by cost, best first."""
        if not safe.any():
            return []
        cfg = self.config
        labels, count = ndimage.label(safe)
        distance = np.hypot(gx - reference[0], gy - reference[1])
        bonus = cfg.clearance_bonus_weight * np.minimum(
            clearance - cfg.required_clearance, cfg.clearance_bonus_cap)
        cost = np.where(safe, distance - bonus, np.inf)
        index = np.arange(1, count + 1)
        best_flat = ndimage.minimum_position(cost, labels, index)
        areas = ndimage.sum(safe, labels, index) * cell * cell
        result = []
        for (row, col), area in zip(best_flat, areas, strict=True):
            result.append(SiteCandidate(
                position=np.array([gx[row, col], gy[row, col], cfg.ground_z]),
                clearance=float(clearance[row, col]),
                person_clearance=float(person_clear[row, col]),
                distance=float(distance[row, col]), cost=float(cost[row, col]),
                area=float(area)))
        result.sort(key=lambda c: c.cost)
        return result[:cfg.max_candidates]


@dataclass(eq=False)
class SiteTrack:
    """A landing site kept across frames.

    Attributes:
        position: filtered site position [m, map]; clearance: latest clearance [m].
        hits: frames that saw it as a candidate; first_seen, last_seen: sim times [s].

    """

    position: np.ndarray
    clearance: float
    hits: int
    first_seen: float
    last_seen: float


class SiteTracker:
    """Keeps candidates across frames and picks the site to land on.

    Ranking: horizontal distance from the vehicle minus the clearance bonus (the paper's
    "closest" criterion, re-evaluated as the vehicle moves). The chosen site only changes
    when it becomes unsafe or another beats it by ``switch_margin``; ``lock()`` freezes
    it (final descent) except that a re-observed unsafe site is still dropped.
    """

    def __init__(self, config: LandingSiteConfig):
        config.validate()
        self.config = config
        self.tracks: list[SiteTrack] = []
        self.chosen: SiteTrack | None = None
        self.locked = False
        self.last_status = 'no_frame'
        self.rejected: list[tuple[float, np.ndarray, str]] = []
        self.fallback: SiteTrack | None = None

    def reset(self) -> None:
        """Forget every site."""
        self.tracks.clear()
        self.chosen = None
        self.locked = False
        self.last_status = 'no_frame'
        self.rejected.clear()
        self.fallback = None

    def _update_fallback(self, frame: FrameAnalysis) -> None:
        """Keep the least bad cell seen so far; drop it once a frame sees it worse."""
        kept = self.fallback
        if kept is not None and frame.is_safe(kept.position[:2],
                                              self.config.fallback_required) is False:
            self.rejected.append((frame.t, kept.position.copy(), 'least bad site not clear'))
            kept = None
        new = frame.fallback
        if new is not None and (kept is None or new.clearance > kept.clearance):
            kept = SiteTrack(new.position.copy(), new.clearance, 1, frame.t, frame.t)
        self.fallback = kept

    def lock(self, locked: bool = True) -> None:
        """Freeze (or release) the chosen site."""
        self.locked = locked

    def _cost(self, track: SiteTrack, vehicle_xy: np.ndarray) -> float:
        cfg = self.config
        bonus = cfg.clearance_bonus_weight * min(track.clearance - cfg.required_clearance,
                                                 cfg.clearance_bonus_cap)
        return float(np.hypot(*(track.position[:2] - vehicle_xy))) - bonus

    def update(self, frame: FrameAnalysis, vehicle_xy) -> SiteTrack | None:
        """Fold one frame in and return the chosen site (or None)."""
        cfg = self.config
        vehicle_xy = np.asarray(vehicle_xy, dtype=float)[:2]
        self.last_status = frame.status
        if frame.status in ('too_low', 'not_looking_down'):
            return self.chosen
        self._update_fallback(frame)
        matched: set[int] = set()
        for cand in frame.candidates:
            best, best_d = None, cfg.associate_radius
            for i, track in enumerate(self.tracks):
                d = float(np.hypot(*(track.position[:2] - cand.position[:2])))
                if d <= best_d and i not in matched:
                    best, best_d = i, d
            if best is None:
                self.tracks.append(SiteTrack(cand.position.copy(), cand.clearance, 1,
                                             frame.t, frame.t))
                matched.add(len(self.tracks) - 1)
            else:
                track = self.tracks[best]
                if not (self.locked and track is self.chosen):
                    # Running mean: the site estimate averages pose noise between frames.
                    w = 1.0 / min(track.hits + 1, 10)
                    track.position = (1.0 - w) * track.position + w * cand.position
                track.clearance = cand.clearance
                track.hits += 1
                track.last_seen = frame.t
                matched.add(best)
        keep = []
        for i, track in enumerate(self.tracks):
            if i not in matched and frame.is_safe(track.position[:2]) is False:
                self.rejected.append((frame.t, track.position.copy(), 'obstacle in view'))
                continue
            if frame.t - track.last_seen > cfg.max_age:
                continue
            keep.append(track)
        self.tracks = keep
        if self.chosen is not None and self.chosen not in self.tracks:
            self.chosen = None
            self.locked = False
        ready = [tr for tr in self.tracks if tr.hits >= cfg.min_hits]
        if not ready:
            return self.chosen
        best = min(ready, key=lambda tr: self._cost(tr, vehicle_xy))
        if self.chosen is None:
            self.chosen = best
        elif not self.locked and best is not self.chosen and (
                self._cost(best, vehicle_xy) + cfg.switch_margin
                < self._cost(self.chosen, vehicle_xy)):
            self.chosen = best
        return self.chosen
