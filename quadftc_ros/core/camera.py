"""Downward mono8 pinhole camera rendered from the true pose over a World (ray casting).

Contract (docs/simulator.md, "Camera"): frame `camera` = REP-103 optical frame (x image
right, y image down, z out of the lens), mounted at the body origin looking down body -z
with image up along body +x, so camera x = body -y, camera y = body -x, camera z = body -z.
Intrinsics: square pixels, fx = fy = (width / 2) / tan(fov / 2), principal point at the
image centre ((width - 1) / 2, (height - 1) / 2), no distortion.

Grey levels before noise: free ground 150 with a smooth texture of +-10, obstacle tops 65 and
sides 50, people 230, nothing (beyond the ground's extent, or above the horizon) 0. Then
Gaussian noise of ``noise_std`` grey levels from the seeded generator, rounded and clipped.

Every pixel's ray is intersected with the ground plane and with every shape's vertical prism
(slab test for boxes, quadratic for cylinders), all pixels at once in numpy; the nearest hit
wins. Shapes whose footprint cannot be reached by any ray that meets the ground are culled
first (the rays' horizontal extent spans the camera position and their ground points).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadftc_ros.core.frames import rotation_matrix_from_quat
from quadftc_ros.core.world import PERSON, Shape, World

__all__ = ['CameraConfig', 'DownwardCamera', 'BODY_FROM_CAMERA', 'GROUND_LEVEL',
           'GROUND_TEXTURE', 'OBSTACLE_TOP_LEVEL', 'OBSTACLE_SIDE_LEVEL', 'PERSON_LEVEL',
           'NOTHING_LEVEL']

#: Columns are the camera axes (x right, y down, z optical) expressed in base_link FLU.
BODY_FROM_CAMERA = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
GROUND_LEVEL = 150.0
GROUND_TEXTURE = 10.0
OBSTACLE_TOP_LEVEL = 65.0
OBSTACLE_SIDE_LEVEL = 50.0
PERSON_LEVEL = 230.0
NOTHING_LEVEL = 0.0


@dataclass(frozen=True)
class CameraConfig:
    """Camera image size, field of view, noise and rate.

    Attributes:
        width: image width [px].
        height: image height [px].
        fov_deg: horizontal field of view [deg].
        noise_std: Gaussian pixel noise [grey levels].
        period: time between images [sim s] (0 = camera off).

    """

    width: int = 160
    height: int = 120
    fov_deg: float = 90.0
    noise_std: float = 4.0
    period: float = 0.2

    def validate(self) -> None:
        """Raise ValueError with the reason on a meaningless configuration."""
        if self.width < 2 or self.height < 2:
            raise ValueError(f'camera size must be >= 2 x 2, got {self.width} x {self.height}')
        if not (math.isfinite(self.fov_deg) and 0.0 < self.fov_deg < 180.0):
            raise ValueError(f'camera fov_deg must be in (0, 180), got {self.fov_deg}')
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0.0):
            raise ValueError(f'camera noise_std must be >= 0, got {self.noise_std}')
        if not (math.isfinite(self.period) and self.period >= 0.0):
            raise ValueError(f'camera period must be >= 0, got {self.period}')

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) [px]."""
        fx = 0.5 * self.width / math.tan(math.radians(0.5 * self.fov_deg))
        return fx, fx, 0.5 * (self.width - 1), 0.5 * (self.height - 1)


# Ground texture: a smooth periodic pattern in [-1, 1] sampled on a 0.25 m grid (period
# 16 m), looked up instead of evaluated per pixel (transcendentals per pixel cost ~1 ms).
_TEXTURE_CELL = 0.25
_TEXTURE_CELLS = 64


def _make_texture() -> np.ndarray:
    k = 2.0 * math.pi / (_TEXTURE_CELL * _TEXTURE_CELLS)
    i = np.arange(_TEXTURE_CELLS) * _TEXTURE_CELL
    x, y = np.meshgrid(i, i, indexing='ij')
    return (0.5 * np.sin(3 * k * x + 0.3) * np.cos(4 * k * y)
            + 0.5 * np.sin(9 * k * (x + y))).ravel()


_TEXTURE = _make_texture()


def _ground_texture(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The ground texture in [-1, 1] at ground points (x, y) [m, map]."""
    ix = np.floor(x * (1.0 / _TEXTURE_CELL)).astype(np.int64) & (_TEXTURE_CELLS - 1)
    iy = np.floor(y * (1.0 / _TEXTURE_CELL)).astype(np.int64) & (_TEXTURE_CELLS - 1)
    return _TEXTURE[ix * _TEXTURE_CELLS + iy]


class DownwardCamera:
    """Renders mono8 images of a World from a pose."""

    def __init__(self, config: CameraConfig, world: World, rng: np.random.Generator) -> None:
        """Validate the configuration and precompute the pixel rays in the body frame."""
        config.validate()
        self.config = config
        self.world = world
        self.rng = rng
        fx, fy, cx, cy = config.intrinsics
        u, v = np.meshgrid(np.arange(config.width, dtype=float),
                           np.arange(config.height, dtype=float))
        rays_camera = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1)
        self._rays_body = rays_camera.reshape(-1, 3) @ BODY_FROM_CAMERA.T
        # The 8 corners of each shape's bounding box (footprint circle x height) [m, map].
        z0 = world.ground_z
        self._corners = np.array([
            [[s.center[0] + sx * s.bounding_radius, s.center[1] + sy * s.bounding_radius, z]
             for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for z in (z0, z0 + s.height)]
            for s in world.shapes]).reshape(-1, 8, 3)

    def render_clean(self, position, quaternion) -> np.ndarray:
        """Noise-free grey levels, float (height x width), from the true pose.

        Args:
            position: camera (= body origin) position [m, map].
            quaternion: body attitude [w, x, y, z], body FLU -> map.

        """
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(quaternion))):
            raise ValueError(f'camera pose is not finite: {position}, {quaternion}')
        cfg, world = self.config, self.world
        shape2d = (cfg.height, cfg.width)
        origin = tuple(float(v) for v in position)
        ox, oy, oz = origin
        rotation = rotation_matrix_from_quat(quaternion)
        rays = self._rays_body @ rotation.T
        dx, dy, dz = (rays[:, i].reshape(shape2d) for i in range(3))
        down = dz < -1e-9
        with np.errstate(divide='ignore', invalid='ignore'):
            t_ground = np.where(down, (world.ground_z - oz) / dz, np.inf)
        t_ground = np.maximum(t_ground, 0.0)
        gx, gy = ox + t_ground * dx, oy + t_ground * dy
        value = np.full(shape2d, NOTHING_LEVEL)
        on_ground = down & world.inside_extent(gx, gy)
        value[on_ground] = GROUND_LEVEL + GROUND_TEXTURE * _ground_texture(gx[on_ground],
                                                                           gy[on_ground])
        if not down.any():
            return value
        xs, ys = gx[down], gy[down]
        box = (min(xs.min(), ox), max(xs.max(), ox), min(ys.min(), oy), max(ys.max(), oy))
        t_best = np.where(down, t_ground, np.inf)
        # map -> camera optical frame, for the image-space bounding rectangle of each shape.
        camera_from_map = BODY_FROM_CAMERA.T @ rotation.T
        rectangles = self._image_rectangles(origin, camera_from_map)
        for shape, window in zip(world.shapes, rectangles, strict=True):
            r = shape.bounding_radius
            cxs, cys = shape.center
            if window is None or cxs + r < box[0] or cxs - r > box[1] or \
                    cys + r < box[2] or cys - r > box[3]:
                continue
            self._cast(shape, origin, dx[window], dy[window], dz[window], t_ground[window],
                       t_best[window], value[window])
        return value

    def _image_rectangles(self, origin, camera_from_map) -> list[tuple[slice, slice] | None]:
        """Per shape, the pixel rows/columns that can see it, or None when outside the image.

        The shape's bounding box is projected into the image.
        """
        cfg = self.config
        points = (self._corners - np.asarray(origin)) @ camera_from_map.T  # (S, 8, 3)
        depth = points[:, :, 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            u = cfg.intrinsics[0] * points[:, :, 0] / depth + cfg.intrinsics[2]
            v = cfg.intrinsics[1] * points[:, :, 1] / depth + cfg.intrinsics[3]
        behind = np.any(depth <= 1e-6, axis=1)
        u0 = np.floor(np.nan_to_num(u.min(axis=1))).clip(0, cfg.width).astype(int)
        u1 = np.ceil(np.nan_to_num(u.max(axis=1)) + 1).clip(0, cfg.width).astype(int)
        v0 = np.floor(np.nan_to_num(v.min(axis=1))).clip(0, cfg.height).astype(int)
        v1 = np.ceil(np.nan_to_num(v.max(axis=1)) + 1).clip(0, cfg.height).astype(int)
        result: list[tuple[slice, slice] | None] = []
        for i in range(len(self.world.shapes)):
            if behind[i]:
                # Part of it is beside or behind the lens: test the whole image.
                result.append((slice(0, cfg.height), slice(0, cfg.width)))
            elif u0[i] >= u1[i] or v0[i] >= v1[i]:
                result.append(None)
            else:
                result.append((slice(v0[i], v1[i]), slice(u0[i], u1[i])))
        return result

    def render(self, position, quaternion, rng: np.random.Generator | None = None
               ) -> np.ndarray:
        """The mono8 image (uint8, height x width, row 0 = top) with pixel noise.

        Args:
            position: [m, map].
            quaternion: [w, x, y, z] body -> map.
            rng: noise source for this image (default: the camera's own generator); the
                node passes one seeded per frame so that an image does not depend on
                which earlier frames were rendered.

        """
        value = self.render_clean(position, quaternion)
        if self.config.noise_std > 0.0:
            value = value + self.config.noise_std * (rng or self.rng).standard_normal(
                value.shape, dtype=np.float32)
        return np.clip(np.rint(value), 0, 255).astype(np.uint8)

    def _cast(self, shape: Shape, origin, dx, dy, dz, t_ground, t_best, value) -> None:
        """Intersect every ray with one prism; update the depth buffer and grey levels."""
        ox, oy, oz = origin
        top = self.world.ground_z + shape.height
        with np.errstate(divide='ignore', invalid='ignore'):
            # Vertical slab: between the top face and the ground (dz < 0 for every ray here).
            t_top = (top - oz) / dz
            px, py = ox - shape.center[0], oy - shape.center[1]
            if shape.shape == 'cylinder':
                a = dx * dx + dy * dy
                b = 2.0 * (px * dx + py * dy)
                c = px * px + py * py - shape.radius**2
                root = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
                hits_disc = b * b - 4.0 * a * c >= 0.0
                t_in = np.where(hits_disc, (-b - root) / (2.0 * a), np.inf)
                t_out = np.where(hits_disc, (-b + root) / (2.0 * a), -np.inf)
                vertical = a < 1e-12  # straight down: inside the footprint or not at all
                t_in = np.where(vertical, np.where(c <= 0.0, -np.inf, np.inf), t_in)
                t_out = np.where(vertical, np.where(c <= 0.0, np.inf, -np.inf), t_out)
            else:
                cos_y, sin_y = math.cos(shape.yaw), math.sin(shape.yaw)
                lx, ly = cos_y * px + sin_y * py, -sin_y * px + cos_y * py
                ldx, ldy = cos_y * dx + sin_y * dy, -sin_y * dx + cos_y * dy
                hx, hy = 0.5 * shape.size[0], 0.5 * shape.size[1]
                ax, bx = (-hx - lx) / ldx, (hx - lx) / ldx
                ay, by = (-hy - ly) / ldy, (hy - ly) / ldy
                t_in = np.maximum(np.minimum(ax, bx), np.minimum(ay, by))
                t_out = np.minimum(np.maximum(ax, bx), np.maximum(ay, by))
            enter = np.maximum(np.maximum(t_in, t_top), 0.0)
            leave = np.minimum(t_out, t_ground)
            hit = (enter <= leave) & (enter < t_best)
        if not hit.any():
            return
        t_best[hit] = enter[hit]
        if shape.category == PERSON:
            value[hit] = PERSON_LEVEL
        else:
            # Entering through the top face (t_top is the binding limit) or a side.
            through_top = np.isclose(enter[hit], np.maximum(t_top[hit], 0.0))
            value[hit] = np.where(through_top, OBSTACLE_TOP_LEVEL, OBSTACLE_SIDE_LEVEL)
