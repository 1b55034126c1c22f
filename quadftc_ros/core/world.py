"""The simulated world: a flat ground of finite extent with obstacles and people on it.

Loaded from ``config/worlds/NAME.yaml`` (or a path). Every shape is a vertical prism standing
on the ground: a box (centre, size, yaw) or a cylinder (centre, radius), with a height.
People are cylinders too (a person is about 0.3 m in radius and 1.8 m tall). The camera
renders these shapes (core/camera.py); the helpers below are ground truth for tests and for
scoring a landing (how far from the nearest obstacle or person did it touch down).

YAML layout (all lengths in metres, map ENU; yaw in radians)::

    name: park
    description: ...
    ground: {extent: [x_min, x_max, y_min, y_max], height: 0.0}
    obstacles:
      - {name: tree_1, shape: cylinder, center: [6.0, 3.0], radius: 1.5, height: 7.0}
      - {name: shed, shape: box, center: [20.0, 0.0], size: [8.0, 6.0], yaw: 0.3, height: 4}
    people:
      - {name: walker, center: [12.0, 2.0], radius: 0.3, height: 1.8}
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadftc_ros.core.airframe import default_config_dir, read_yaml_mapping

__all__ = ['Shape', 'World', 'load_world', 'world_path', 'OBSTACLE', 'PERSON']

OBSTACLE = 'obstacle'
PERSON = 'person'


@dataclass(frozen=True)
class Shape:
    """One vertical prism on the ground.

    Attributes:
        name: identifier.
        category: OBSTACLE or PERSON.
        shape: 'box' or 'cylinder'.
        center: (x, y) of the footprint centre [m, map].
        height: height above the ground [m].
        radius: cylinder radius [m] (0 for boxes).
        size: box footprint (length along its x, width along its y) [m] ((0, 0) for cylinders).
        yaw: box orientation about map z [rad].

    """

    name: str
    category: str
    shape: str
    center: tuple[float, float]
    height: float
    radius: float = 0.0
    size: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0

    @property
    def bounding_radius(self) -> float:
        """Radius of a circle around the centre containing the footprint [m]."""
        if self.shape == 'cylinder':
            return self.radius
        return 0.5 * math.hypot(*self.size)

    def distance(self, x: float, y: float) -> float:
        """Scalar :meth:`signed_distance` of one point (x, y) [m, map] (< 0 inside) [m].

        Plain float math (about 1 us against ~10 us for the numpy form on one point): the
        simulator's contact check calls it per physics substep near a shape.
        """
        dx, dy = x - self.center[0], y - self.center[1]
        if self.shape == 'cylinder':
            return math.hypot(dx, dy) - self.radius
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        qx = abs(c * dx + s * dy) - 0.5 * self.size[0]
        qy = abs(-s * dx + c * dy) - 0.5 * self.size[1]
        if qx > 0.0 or qy > 0.0:
            return math.hypot(max(qx, 0.0), max(qy, 0.0))
        return max(qx, qy)

    def half_extent(self) -> tuple[float, float]:
        """Half sizes (x, y) of the footprint's axis-aligned bounding box [m, map]."""
        if self.shape == 'cylinder':
            return self.radius, self.radius
        c, s = abs(math.cos(self.yaw)), abs(math.sin(self.yaw))
        half_l, half_w = 0.5 * self.size[0], 0.5 * self.size[1]
        return c * half_l + s * half_w, s * half_l + c * half_w

    def signed_distance(self, x, y) -> np.ndarray:
        """Horizontal signed distance from points (x, y) to the footprint [m] (< 0 inside)."""
        dx = np.asarray(x, dtype=float) - self.center[0]
        dy = np.asarray(y, dtype=float) - self.center[1]
        if self.shape == 'cylinder':
            return np.hypot(dx, dy) - self.radius
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        # Into the box frame, then the distance to an axis-aligned rectangle.
        qx = np.abs(c * dx + s * dy) - 0.5 * self.size[0]
        qy = np.abs(-s * dx + c * dy) - 0.5 * self.size[1]
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        inside = np.minimum(np.maximum(qx, qy), 0.0)
        return outside + inside


@dataclass(frozen=True)
class World:
    """Ground plane, its extent and the shapes standing on it.

    Attributes:
        name: world name.
        extent: (x_min, x_max, y_min, y_max) of the ground [m, map]; beyond it the camera
            sees nothing (black).
        ground_z: ground height [m, map].
        shapes: obstacles and people.
        description: free text.

    """

    name: str
    extent: tuple[float, float, float, float]
    ground_z: float
    shapes: tuple[Shape, ...]
    description: str = ''

    @property
    def obstacles(self) -> tuple[Shape, ...]:
        """The shapes that are not people."""
        return tuple(s for s in self.shapes if s.category == OBSTACLE)

    @property
    def people(self) -> tuple[Shape, ...]:
        """The people."""
        return tuple(s for s in self.shapes if s.category == PERSON)

    def inside_extent(self, x, y) -> np.ndarray:
        """True where (x, y) [m, map] is on the ground's extent."""
        x_min, x_max, y_min, y_max = self.extent
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        return (x >= x_min) & (x <= x_max) & (y >= y_min) & (y <= y_max)

    def clearance(self, x, y, category: str | None = None) -> np.ndarray:
        """Horizontal distance from (x, y) to the nearest shape footprint [m] (< 0 inside).

        Args:
            x: x [m, map] (scalar or array).
            y: y [m, map], same shape as x.
            category: OBSTACLE or PERSON to consider only those; None = every shape.

        Returns:
            The signed distance (inf when the world has no such shape).

        """
        shapes = [s for s in self.shapes if category is None or s.category == category]
        result = np.full(np.broadcast(np.asarray(x), np.asarray(y)).shape, np.inf)
        for shape in shapes:
            result = np.minimum(result, shape.signed_distance(x, y))
        return result

    def collision(self, position, radius: float) -> tuple[Shape, float] | None:
        """The shape a body of ``radius`` [m] at ``position`` [m, map] is inside, or None.

        Inside = the footprint grown by ``radius`` and lower than the shape's top (a prism
        standing on the ground). Returns the shape of the deepest horizontal intrusion and
        that depth [m]. The simulator's contact model (core/simulator.py) stops a vehicle
        at this boundary; this is the ground truth tests and analyses check it against.
        """
        x, y, z = (float(v) for v in position[:3])
        deepest: tuple[Shape, float] | None = None
        for shape in self.shapes:
            if z >= self.ground_z + shape.height or abs(x - shape.center[0]) > (
                    shape.bounding_radius + radius) or abs(y - shape.center[1]) > (
                    shape.bounding_radius + radius):
                continue
            depth = radius - float(shape.signed_distance(x, y))
            if depth > 0.0 and (deepest is None or depth > deepest[1]):
                deepest = (shape, depth)
        return deepest

    def height_at(self, x, y) -> np.ndarray:
        """Top of whatever stands at (x, y): ground_z, or ground_z + the tallest shape [m]."""
        result = np.full(np.broadcast(np.asarray(x), np.asarray(y)).shape, self.ground_z)
        for shape in self.shapes:
            inside = shape.signed_distance(x, y) <= 0.0
            result = np.where(inside, np.maximum(result, self.ground_z + shape.height), result)
        return result


def world_path(name_or_path: str) -> Path:
    """A world name (config/worlds/NAME.yaml) or a path to a YAML file."""
    candidate = Path(name_or_path)
    if candidate.suffix in ('.yaml', '.yml') or candidate.is_absolute():
        return candidate
    return default_config_dir() / 'worlds' / f'{name_or_path}.yaml'


def _float_tuple(raw, n: int, what: str) -> tuple[float, ...]:
    values = tuple(float(v) for v in raw)
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise ValueError(f'{what} must be {n} finite numbers, got {raw!r}')
    return values


def _shape(raw: dict, category: str, index: int) -> Shape:
    name = str(raw.get('name', f'{category}_{index + 1}'))
    kind = str(raw.get('shape', 'cylinder'))
    height = float(raw.get('height', 1.8 if category == PERSON else 1.0))
    center = _float_tuple(raw['center'], 2, f'{name}.center')
    if not (math.isfinite(height) and height > 0.0):
        raise ValueError(f'{name}: height must be > 0, got {height}')
    if kind == 'cylinder':
        radius = float(raw.get('radius', 0.3 if category == PERSON else 0.5))
        if not (math.isfinite(radius) and radius > 0.0):
            raise ValueError(f'{name}: radius must be > 0, got {radius}')
        return Shape(name, category, kind, center, height, radius=radius)
    if kind == 'box':
        size = _float_tuple(raw['size'], 2, f'{name}.size')
        if min(size) <= 0.0:
            raise ValueError(f'{name}: size must be > 0, got {size}')
        return Shape(name, category, kind, center, height, size=size,
                     yaw=float(raw.get('yaw', 0.0)))
    raise ValueError(f"{name}: shape must be 'box' or 'cylinder', got {kind!r}")


def load_world(name_or_path: str) -> World:
    """Load and validate a world YAML (ValueError with the reason on a bad file)."""
    path = world_path(name_or_path)
    if not path.is_file():
        raise ValueError(f'no world file {path}')
    raw = read_yaml_mapping(path, 'world file')
    try:
        ground = raw.get('ground') or {}
        extent = _float_tuple(ground.get('extent', (-50.0, 50.0, -50.0, 50.0)), 4,
                              'ground.extent')
        if extent[0] >= extent[1] or extent[2] >= extent[3]:
            raise ValueError(f'ground.extent must be [x_min, x_max, y_min, y_max], got '
                             f'{extent}')
        shapes = [_shape(s, OBSTACLE, i) for i, s in enumerate(raw.get('obstacles') or [])]
        shapes += [_shape(s, PERSON, i) for i, s in enumerate(raw.get('people') or [])]
        return World(name=str(raw.get('name', path.stem)), extent=extent,
                     ground_z=float(ground.get('height', 0.0)), shapes=tuple(shapes),
                     description=str(raw.get('description', '')))
    except (AttributeError, KeyError, TypeError) as error:
        # A list where a mapping belongs, a missing key, a non-number: say which file.
        raise ValueError(f'world file {path} is malformed: {error!r}') from error
