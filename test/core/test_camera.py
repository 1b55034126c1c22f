"""Unit tests of core/camera.py and core/world.py: geometry, grey levels, noise, worlds."""

import math

import numpy as np
import pytest

from quadftc_ros.core.camera import (
    GROUND_LEVEL,
    GROUND_TEXTURE,
    NOTHING_LEVEL,
    OBSTACLE_SIDE_LEVEL,
    OBSTACLE_TOP_LEVEL,
    PERSON_LEVEL,
    CameraConfig,
    DownwardCamera,
)
from quadftc_ros.core.frames import quat_from_euler, rotation_matrix_from_quat
from quadftc_ros.core.world import OBSTACLE, PERSON, Shape, World, load_world

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
EXTENT = (-100.0, 100.0, -100.0, 100.0)


def _world(*shapes: Shape) -> World:
    return World('test', EXTENT, 0.0, tuple(shapes))


def _person(x: float, y: float, radius: float = 0.3) -> Shape:
    return Shape('p', PERSON, 'cylinder', (x, y), 1.8, radius=radius)


def _camera(world: World, **kwargs) -> DownwardCamera:
    return DownwardCamera(CameraConfig(**kwargs), world, np.random.default_rng(0))


def test_intrinsics_follow_the_documented_pinhole_model():
    fx, fy, cx, cy = CameraConfig(width=160, height=120, fov_deg=90.0).intrinsics
    assert (fx, fy, cx, cy) == pytest.approx((80.0, 80.0, 79.5, 59.5), rel=1e-12)


def test_level_camera_over_empty_ground_sees_only_textured_ground():
    image = _camera(_world()).render_clean([3.0, -2.0, 10.0], LEVEL)
    assert image.shape == (120, 160)
    assert image.min() >= GROUND_LEVEL - GROUND_TEXTURE - 1e-9
    assert image.max() <= GROUND_LEVEL + GROUND_TEXTURE + 1e-9
    assert image.std() > 1.0  # textured, not flat


def test_shapes_right_below_are_seen_at_the_image_centre():
    pole = Shape('pole', OBSTACLE, 'cylinder', (3.0, -2.0), 4.0, radius=1.0)
    image = _camera(_world(pole)).render_clean([3.0, -2.0, 10.0], LEVEL)
    assert image[59:61, 79:81] == pytest.approx(np.full((2, 2), OBSTACLE_TOP_LEVEL))
    # Straight above it, only its top is visible; 5 m to the side, its wall shows too.
    assert (image == OBSTACLE_SIDE_LEVEL).sum() == 0
    image = _camera(_world(pole)).render_clean([-2.0, -2.0, 10.0], LEVEL)
    assert (image == OBSTACLE_SIDE_LEVEL).sum() > 20
    assert (image == OBSTACLE_TOP_LEVEL).sum() > 20
    image = _camera(_world(_person(3.0, -2.0))).render_clean([3.0, -2.0, 10.0], LEVEL)
    assert image[59:61, 79:81] == pytest.approx(np.full((2, 2), PERSON_LEVEL))


def test_image_up_is_body_forward_and_image_right_is_body_right():
    # Level, yaw 0, 20 m up: a person 4 m ahead (+x) appears above the centre, one 4 m to
    # the right (-y) right of it; the top disc (1.8 m tall) is 18.2 m below the lens.
    altitude, offset = 20.0, 4.0
    shift = 80.0 * offset / (altitude - 1.8)
    ahead = _camera(_world(_person(offset, 0.0))).render_clean([0.0, 0.0, altitude], LEVEL)
    rows, cols = np.nonzero(ahead == PERSON_LEVEL)
    assert rows.min() == pytest.approx(59.5 - shift, abs=2.5)
    assert cols.mean() == pytest.approx(79.5, abs=1.0)
    right = _camera(_world(_person(0.0, -offset))).render_clean([0.0, 0.0, altitude], LEVEL)
    rows, cols = np.nonzero(right == PERSON_LEVEL)
    assert cols.max() == pytest.approx(79.5 + shift, abs=2.5)
    assert rows.mean() == pytest.approx(59.5, abs=1.0)
    # With yaw = +90 deg (facing +y) the person at +x is on the vehicle's right: image right.
    yawed = _camera(_world(_person(offset, 0.0))).render_clean(
        [0.0, 0.0, altitude], quat_from_euler(0.0, 0.0, math.pi / 2))
    rows, cols = np.nonzero(yawed == PERSON_LEVEL)
    assert cols.mean() > 79.5 + 0.5 * shift and abs(rows.mean() - 59.5) < 1.0


def test_a_tilted_camera_sees_at_its_centre_the_ground_point_along_body_minus_z():
    for roll, pitch, yaw in ((0.3, 0.0, 0.0), (0.0, -0.25, 0.8), (0.2, 0.2, -1.0)):
        q = quat_from_euler(roll, pitch, yaw)
        axis = rotation_matrix_from_quat(q) @ np.array([0.0, 0.0, -1.0])
        origin = np.array([1.0, 2.0, 15.0])
        target = origin + (-origin[2] / axis[2]) * axis  # on the ground (people are short)
        # A flat marker (a 2 cm tall person) so that the ground point is what counts.
        marker = Shape('m', PERSON, 'cylinder', (target[0], target[1]), 0.02, radius=0.5)
        image = _camera(_world(marker)).render_clean(origin, q)
        assert np.all(image[59:61, 79:81] == PERSON_LEVEL), (roll, pitch, yaw)


def test_beyond_the_ground_extent_the_camera_sees_nothing():
    world = World('edge', (-10.0, 10.0, -10.0, 10.0), 0.0, ())
    image = _camera(world).render_clean([10.0, 0.0, 10.0], LEVEL)
    # The image's top half looks beyond x = 10 m.
    assert np.all(image[:55] == NOTHING_LEVEL)
    assert np.all(image[65:] >= GROUND_LEVEL - GROUND_TEXTURE)


def test_noise_has_the_configured_std_and_the_seed_repeats_the_image():
    world = load_world('park')
    pose = ([8.0, 6.0, 10.0], quat_from_euler(0.05, -0.03, 0.3))
    a = DownwardCamera(CameraConfig(noise_std=4.0), world, np.random.default_rng(5))
    b = DownwardCamera(CameraConfig(noise_std=4.0), world, np.random.default_rng(5))
    img_a, img_b = a.render(*pose), b.render(*pose)
    assert img_a.dtype == np.uint8
    np.testing.assert_array_equal(img_a, img_b)
    residual = img_a.astype(float) - a.render_clean(*pose)
    # Rounding adds 1/12 grey level^2 of variance to the 16 of the noise.
    assert residual.std() == pytest.approx(math.sqrt(16.0 + 1.0 / 12.0), rel=0.03)


def test_obstacles_and_people_are_separable_from_free_ground_by_threshold():
    # The bands the landing-site detector uses: free ground [110, 195), people >= 195.
    world = load_world('park')
    camera = DownwardCamera(CameraConfig(), world, np.random.default_rng(1))
    pose = ([8.0, 6.0, 10.0], quat_from_euler(0.0, 0.0, 0.0))
    clean, noisy = camera.render_clean(*pose), camera.render(*pose).astype(float)

    def classes(image):
        return np.where(image >= 195, 2, np.where(image >= 110, 0, 1))

    truth = classes(clean)
    assert {0, 1, 2} <= set(np.unique(truth))
    assert np.mean(classes(noisy) != truth) < 1e-3


def test_worlds_load_with_obstacles_people_and_ground_truth_helpers():
    park = load_world('park')
    field = load_world('open_field')
    assert len(park.obstacles) >= 8 and len(park.people) >= 5
    assert len(field.obstacles) >= 2 and len(field.people) >= 1
    village = load_world('village')
    assert len(village.obstacles) >= 10 and len(village.people) >= 4
    # Take-off point of the demo is clear by 3 m; inside a tree the clearance is negative.
    assert park.clearance(0.0, 0.0) > 3.0
    assert park.clearance(6.0, 4.0) == pytest.approx(-1.5)
    assert park.height_at(6.0, 4.0) == pytest.approx(7.0)
    assert park.height_at(0.0, 0.0) == pytest.approx(0.0)
    assert park.clearance(12.0, 3.5, category=PERSON) == pytest.approx(0.2)


def test_box_signed_distance_respects_its_yaw():
    box = Shape('b', OBSTACLE, 'box', (0.0, 0.0), 1.0, size=(4.0, 2.0), yaw=math.pi / 2)
    # Rotated by 90 deg: 4 m long along map y, 2 m along map x.
    assert box.signed_distance(0.0, 2.5) == pytest.approx(0.5)
    assert box.signed_distance(1.5, 0.0) == pytest.approx(0.5)
    assert box.signed_distance(0.0, 0.0) == pytest.approx(-1.0)
    assert box.signed_distance(2.0, 3.0) == pytest.approx(math.hypot(1.0, 1.0))


def test_bad_world_files_are_rejected_with_a_reason(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('ground: {extent: [10, 0, 0, 10]}\n')
    with pytest.raises(ValueError, match='extent'):
        load_world(str(bad))
    bad.write_text('obstacles: [{name: x, shape: cone, center: [0, 0]}]\n')
    with pytest.raises(ValueError, match='cone'):
        load_world(str(bad))
    bad.write_text('people: [{name: p, center: [0, 0], radius: -1}]\n')
    with pytest.raises(ValueError, match='radius'):
        load_world(str(bad))
    with pytest.raises(ValueError, match='no world file'):
        load_world(str(tmp_path / 'missing.yaml'))
    # Broken YAML or the wrong structure: still a ValueError naming the file (the sim node
    # rejects the parameter with it instead of dying in its callback).
    for text, reason in (('ground: [1, 2\n', 'not valid YAML'), ('- a\n- b\n', 'mapping'),
                         ('obstacles: [5]\n', 'malformed')):
        bad.write_text(text)
        with pytest.raises(ValueError, match=reason):
            load_world(str(bad))


def test_a_non_finite_pose_is_rejected():
    with pytest.raises(ValueError, match='not finite'):
        _camera(_world()).render([0.0, float('nan'), 10.0], LEVEL)


def test_invalid_camera_config_is_rejected():
    for kwargs in ({'width': 1}, {'fov_deg': 180.0}, {'noise_std': -1.0}, {'period': -0.1}):
        with pytest.raises(ValueError):
            CameraConfig(**kwargs).validate()
