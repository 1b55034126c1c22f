"""Camera image (mono8) and pinhole intrinsics <-> sensor_msgs Image/CameraInfo."""

from __future__ import annotations

import math

import numpy as np

from quadftc_ros.nodes.msgs.stamps import time_to_msg
from quadftc_ros.wire.errors import MessageError

__all__ = ['image_to_msg', 'image_from_msg', 'camera_intrinsics_to_msg', 'camera_model_from_msg']


def image_to_msg(t: float, pixels, frame_id: str = 'camera'):
    """2-D uint8 array (row 0 = image top) -> sensor_msgs/Image, encoding mono8."""
    from sensor_msgs.msg import Image

    pixels = np.ascontiguousarray(pixels, dtype=np.uint8)
    if pixels.ndim != 2:
        raise MessageError(f'mono8 image needs a 2-D array, got shape {pixels.shape}')
    msg = Image()
    msg.header.stamp = time_to_msg(t)
    msg.header.frame_id = frame_id
    msg.height, msg.width = (int(v) for v in pixels.shape)
    msg.encoding = 'mono8'
    msg.is_bigendian = 0
    msg.step = msg.width
    msg.data = pixels.tobytes()
    return msg


def image_from_msg(msg) -> np.ndarray:
    """sensor_msgs/Image (mono8) -> 2-D uint8 array (height x width)."""
    if msg.encoding != 'mono8':
        raise MessageError(f'expected mono8, got {msg.encoding!r}')
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if data.size != msg.step * msg.height:
        raise MessageError(f'image data has {data.size} bytes for {msg.height} x {msg.step}')
    return data.reshape(msg.height, msg.step)[:, :msg.width].copy()


def camera_intrinsics_to_msg(t: float, width: int, height: int, fx: float, fy: float,
                             cx: float, cy: float, frame_id: str = 'camera'):
    """Pinhole intrinsics [pixels] -> sensor_msgs/CameraInfo (plumb_bob, no distortion)."""
    from sensor_msgs.msg import CameraInfo

    msg = CameraInfo()
    msg.header.stamp = time_to_msg(t)
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(width), int(height)
    msg.distortion_model = 'plumb_bob'
    msg.d = [0.0] * 5
    msg.k = [float(fx), 0.0, float(cx), 0.0, float(fy), float(cy), 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [float(fx), 0.0, float(cx), 0.0, 0.0, float(fy), float(cy), 0.0, 0.0, 0.0, 1.0,
             0.0]
    return msg


def camera_model_from_msg(msg):
    """sensor_msgs/CameraInfo -> core CameraModel (pinhole K; mounting of docs/simulator.md)."""
    from quadftc_ros.core.landing_site import CameraModel

    if len(msg.k) != 9 or not all(math.isfinite(float(v)) for v in msg.k):
        raise MessageError('camera_info K must be 9 finite numbers')
    model = CameraModel.from_k(msg.width, msg.height, msg.k)
    try:
        model.validate()
    except ValueError as error:
        raise MessageError(str(error)) from error
    return model
