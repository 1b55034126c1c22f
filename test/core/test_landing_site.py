"""Landing-site detection on synthetic images with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from quadftc_ros.core.frames import rotation_matrix_from_euler
from quadftc_ros.core.landing_site import (
    CLASS_FREE,
    CLASS_OBSTACLE,
    CameraModel,
    LandingSiteConfig,
    LandingSiteDetector,
    SiteTracker,
)

GROUND, OBSTACLE, PERSON = 150, 60, 230
CAMERA = CameraModel(width=160, height=120, fx=100.0, fy=100.0, cx=79.5, cy=59.5)
CONFIG = LandingSiteConfig(vehicle_radius=0.35, margin=0.5, person_margin=2.0)
REQ = CONFIG.required_clearance


def render(shapes, position, euler=(0.0, 0.0, 0.0), background=GROUND, camera=CAMERA,
           rng=None, noise_fraction=0.0):
    """Flat-world test renderer: each pixel's ray meets z = 0; shapes paint the ground.

    shapes: list of ('disc', cx, cy, r, value) or ('box', x0, y0, x1, y1, value).
    """
    r_map_cam = rotation_matrix_from_euler(*euler) @ camera.body_from_camera
    v, u = np.mgrid[0:camera.height, 0:camera.width].astype(float)
    rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy,
                     np.ones_like(u)], axis=-1) @ r_map_cam.T
    s = -position[2] / rays[..., 2]
    gx = position[0] + s * rays[..., 0]
    gy = position[1] + s * rays[..., 1]
    image = np.full(u.shape, background, dtype=np.uint8)
    for shape in shapes:
        if shape[0] == 'disc':
            _, cx, cy, r, value = shape
            image[np.hypot(gx - cx, gy - cy) <= r] = value
        else:
            _, x0, y0, x1, y1, value = shape
            image[(gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)] = value
    if noise_fraction > 0.0:
        flip = rng.random(image.shape) < noise_fraction
        image[flip] = rng.integers(0, 256, size=int(flip.sum()))
    return image


def best(shapes, position, euler=(0.0, 0.0, 0.0), **kwargs):
    detector = LandingSiteDetector(CONFIG)
    image = render(shapes, np.asarray(position, float), euler, **kwargs)
    return detector.analyse(image, CAMERA, position, euler, t=0.0)


def test_free_centre_gives_the_point_below_the_vehicle():
    frame = best([], (2.0, 3.0, 10.0))
    assert frame.status == 'ok'
    np.testing.assert_allclose(frame.candidates[0].position[:2], [2.0, 3.0], atol=0.1)
    assert frame.candidates[0].clearance >= REQ


def test_blocked_centre_gives_the_nearest_point_with_enough_clearance():
    radius = 1.5
    frame = best([('disc', 0.0, 0.0, radius, OBSTACLE)], (0.0, 0.0, 10.0))
    site = frame.candidates[0].position[:2]
    # Nearest safe point: obstacle radius + required clearance, within two grid cells.
    np.testing.assert_allclose(np.hypot(*site), radius + REQ, atol=2 * frame.cell_size)
    assert np.hypot(*site) - radius >= REQ - frame.cell_size


def test_only_gap_is_taken_and_a_person_next_to_it_vetoes_it():
    # Everything is obstacle except a 3 m x 3 m clearing centred at (4, 2).
    clearing = ('box', 2.5, 0.5, 5.5, 3.5, GROUND)
    frame = best([clearing], (0.0, 0.0, 10.0), background=OBSTACLE)
    assert frame.status == 'ok'
    # The clearing's safe core is [2.5 + REQ, 5.5 - REQ] x [0.5 + REQ, 3.5 - REQ]; its
    # point closest to the image centre (0, 0) is the near corner.
    np.testing.assert_allclose(frame.candidates[0].position[:2], [2.5 + REQ, 0.5 + REQ],
                               atol=2 * frame.cell_size)
    assert frame.candidates[0].clearance >= REQ
    # A person standing in the clearing near its far edge: people need radius + 2 m =
    # 2.35 m, and every point of the safe core is within 1.7 m of the person's edge.
    person = ('disc', 4.0, 3.2, 0.3, PERSON)
    frame = best([clearing, person], (0.0, 0.0, 10.0), background=OBSTACLE)
    assert frame.status == 'no_free_area'
    assert frame.candidates == []


def test_person_pushes_the_site_further_than_an_obstacle_would():
    shape = ('disc', 0.0, 0.0, 0.3, PERSON)
    frame = best([shape], (0.0, 0.0, 10.0))
    site = frame.candidates[0].position[:2]
    assert np.hypot(*site) >= 0.3 + CONFIG.required_person_clearance - frame.cell_size


def test_nothing_free_is_reported():
    frame = best([], (0.0, 0.0, 10.0), background=OBSTACLE)
    assert frame.status == 'no_free_area'
    assert frame.candidates == []


def test_projection_uses_the_estimated_tilt_and_yaw():
    euler = (np.radians(10.0), np.radians(-5.0), np.radians(30.0))
    frame = best([('disc', 1.0, -2.0, 0.8, OBSTACLE)], (0.0, 0.0, 8.0), euler)
    assert frame.observed_class((1.0, -2.0)) == CLASS_OBSTACLE
    assert frame.observed_class((1.0, -2.0 + 1.5)) == CLASS_FREE
    # Reference = ground point under the image centre, displaced by the tilt.
    r = rotation_matrix_from_euler(*euler) @ CAMERA.body_from_camera
    axis = r[:, 2]
    expected = -8.0 / axis[2] * axis[:2]
    np.testing.assert_allclose(frame.reference[:2], expected, atol=1e-9)


def test_pixel_noise_does_not_create_obstacles():
    rng = np.random.default_rng(3)
    frame = best([], (0.0, 0.0, 10.0), rng=rng, noise_fraction=0.02)
    np.testing.assert_allclose(frame.candidates[0].position[:2], [0.0, 0.0], atol=0.1)


def test_too_low_to_judge_is_reported():
    frame = best([], (0.0, 0.0, 0.5))
    assert frame.status == 'too_low'


def test_bad_input_raises():
    detector = LandingSiteDetector(CONFIG)
    with pytest.raises(ValueError):
        detector.analyse(np.zeros((10, 10), np.uint8), CAMERA, (0, 0, 10), (0, 0, 0))
    with pytest.raises(ValueError):
        detector.analyse(np.zeros((120, 160), np.uint8), CAMERA, (0, np.nan, 10), (0, 0, 0))
    with pytest.raises(ValueError):
        LandingSiteConfig(person_band=(150, 250)).validate()


def test_tracker_needs_hits_and_drops_a_site_that_becomes_occupied():
    tracker = SiteTracker(CONFIG)
    detector = LandingSiteDetector(CONFIG)
    pos = np.array([0.0, 0.0, 10.0])
    frame = detector.analyse(render([], pos), CAMERA, pos, (0, 0, 0), t=0.0)
    assert tracker.update(frame, pos) is None  # min_hits = 2
    frame = detector.analyse(render([], pos), CAMERA, pos, (0, 0, 0), t=0.2)
    chosen = tracker.update(frame, pos)
    np.testing.assert_allclose(chosen.position[:2], [0.0, 0.0], atol=0.1)
    tracker.lock()
    # A person walks onto the chosen site: it must be dropped even though locked.
    occupied = render([('disc', 0.0, 0.0, 0.3, PERSON)], pos)
    frame = detector.analyse(occupied, CAMERA, pos, (0, 0, 0), t=0.4)
    after = tracker.update(frame, pos)
    assert after is None or np.hypot(*after.position[:2]) >= 2.3
    assert tracker.rejected


def test_tracker_keeps_the_chosen_site_against_a_marginally_better_one():
    tracker = SiteTracker(CONFIG)
    detector = LandingSiteDetector(CONFIG)
    pos = np.array([0.0, 0.0, 10.0])
    for t in (0.0, 0.2):
        tracker.update(detector.analyse(render([], pos), CAMERA, pos, (0, 0, 0), t=t), pos)
    first = tracker.chosen
    moved = np.array([0.5, 0.0, 10.0])  # the new nadir is 0.5 m away: below switch_margin
    frame = detector.analyse(render([], moved), CAMERA, moved, (0, 0, 0), t=0.4)
    # The new nadir candidate associates with the old track (within 1 m) and refines it.
    assert tracker.update(frame, moved) is first


def test_the_fast_3x3_median_is_scipys_to_the_bit():
    from scipy import ndimage

    from quadftc_ros.core.landing_site import median3

    rng = np.random.default_rng(7)
    shapes = [(120, 160), (1, 1), (1, 5), (5, 1), (2, 2), (3, 7)]
    images = [rng.integers(0, 256, shape, dtype=np.uint8) for shape in shapes]
    images += [rng.integers(0, 256, (6, 8), dtype=np.uint8) for _ in range(500)]
    images.append(np.full((9, 9), 200, dtype=np.uint8))
    for image in images:
        expected = ndimage.median_filter(image, size=3, mode='nearest')
        got = median3(image)
        assert got.dtype == np.uint8 and got.shape == image.shape
        assert np.array_equal(got, expected)


def test_when_nothing_is_safe_the_least_bad_cell_is_the_one_with_most_clearance():
    # Two gaps in an obstacle field, both too small for a site (0.85 m clearance): a
    # 0.6 m and a 0.75 m disc. The least bad is the larger one's centre (0.75 m >= 0.5 m).
    gaps = [('disc', -3.0, 0.0, 0.6, GROUND), ('disc', 3.0, 1.0, 0.75, GROUND)]
    frame = best(gaps, (0.0, 0.0, 10.0), background=OBSTACLE)
    assert frame.status == 'no_free_area' and frame.candidates == []
    fallback = frame.fallback
    np.testing.assert_allclose(fallback.position[:2], [3.0, 1.0], atol=frame.cell_size)
    assert 0.75 - frame.cell_size <= fallback.clearance < REQ
    assert CONFIG.fallback_required == pytest.approx((0.5, 2.35))
    # Against the site clearance it is unsafe; against the least bad rule it is fine.
    assert frame.is_safe((3.0, 1.0)) is False
    assert frame.is_safe((3.0, 1.0), CONFIG.fallback_required) is True
    assert frame.is_safe((0.0, 0.0), CONFIG.fallback_required) is False  # on the obstacle
    # A gap the body does not fit in (0.45 m) is no least bad cell; a free area gives none.
    assert best([('disc', 0.0, 0.0, 0.45, GROUND)], (0.0, 0.0, 10.0),
                background=OBSTACLE).fallback is None
    assert best([], (0.0, 0.0, 10.0)).fallback is None
    with pytest.raises(ValueError, match='fallback_margin'):
        LandingSiteConfig(fallback_margin=0.6).validate()  # more than the site margin


def test_tracker_keeps_the_best_least_bad_cell_and_drops_it_once_seen_blocked():
    tracker = SiteTracker(CONFIG)
    small = [('disc', -3.0, 0.0, 0.6, GROUND)]
    tracker.update(best(small, (0.0, 0.0, 10.0), background=OBSTACLE), (0.0, 0.0))
    np.testing.assert_allclose(tracker.fallback.position[:2], [-3.0, 0.0], atol=0.1)
    larger = small + [('disc', 3.0, 1.0, 0.75, GROUND)]
    tracker.update(best(larger, (0.0, 0.0, 10.0), background=OBSTACLE), (0.0, 0.0))
    np.testing.assert_allclose(tracker.fallback.position[:2], [3.0, 1.0], atol=0.1)
    # A later frame without the larger gap (something moved onto it): the smaller one.
    tracker.update(best(small, (0.0, 0.0, 10.0), background=OBSTACLE), (0.0, 0.0))
    np.testing.assert_allclose(tracker.fallback.position[:2], [-3.0, 0.0], atol=0.1)
    assert tracker.rejected[-1][2] == 'least bad site not clear'
    tracker.reset()
    assert tracker.fallback is None
