"""sensor_msgs images -> numpy: the one decoding of colour and depth, for bags (rosbags) and the live node (rospy,
rclpy) alike.

Colour: Image (rgb8, bgr8, rgba8, bgra8, mono8) or CompressedImage (JPEG, PNG) -> RGB uint8. Depth: Image 16UC1 /
mono16 (millimetres, or a RealSense recording's depth units) or 32FC1 (metres) -> metres, float32, 0 = no data.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from vinetrain.core.errors import VinetrainError

COLOUR_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}
TO_RGB = {"bgr8": cv2.COLOR_BGR2RGB, "rgba8": cv2.COLOR_RGBA2RGB, "bgra8": cv2.COLOR_BGRA2RGB,
          "mono8": cv2.COLOR_GRAY2RGB}
# 16-bit depth is in depth units (millimetres unless a RealSense recording says otherwise); 32FC1 in metres.
# librealsense records Z16 depth as mono16.
DEPTH_DTYPES = {"16UC1": "u2", "mono16": "u2", "32FC1": "f4"}
MM = 0.001  # metres per unit of 16-bit depth by the ROS convention


def stamp_ns(msg: Any) -> int:
    """The header stamp in nanoseconds, of a ROS 1 message (rospy: secs, nsecs) or a ROS 2 one (rclpy and rosbags,
    which reads ROS 1 bags into ROS 2 types: sec, nanosec)."""
    stamp = msg.header.stamp
    seconds = stamp.secs if hasattr(stamp, "secs") else stamp.sec
    nanoseconds = stamp.nsecs if hasattr(stamp, "nsecs") else stamp.nanosec
    return int(seconds) * 1_000_000_000 + int(nanoseconds)


def _bytes(msg: Any) -> np.ndarray:
    # rospy gives `data` as bytes, rclpy as an array of uint8, rosbags as a numpy array.
    if isinstance(msg.data, bytes | bytearray | memoryview):
        return np.frombuffer(msg.data, dtype=np.uint8)
    return np.asarray(msg.data, dtype=np.uint8).ravel()


def _pixels(msg: Any, channels: int, dtype: str, where: str) -> np.ndarray:
    """The height x width x channels pixels of a sensor_msgs/Image, without the padding at the end of its rows."""
    height, width = int(msg.height), int(msg.width)
    kind = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    row_bytes = width * channels * kind.itemsize
    step = int(msg.step) or row_bytes
    data = _bytes(msg)
    # Some publishers leave out the padding of the last row: only the bytes of its pixels are required.
    if height == 0 or width == 0 or step < row_bytes or data.size < step * (height - 1) + row_bytes:
        raise VinetrainError(f"{where}: {data.size} bytes do not hold a {width}x{height} {msg.encoding} image of "
                             f"step {step}")
    if data.size < step * height:
        data = np.concatenate([data, np.zeros(step * height - data.size, np.uint8)])
    rows = np.ascontiguousarray(data[: step * height].reshape(height, step)[:, :row_bytes])
    return rows.view(kind).reshape(height, width, channels)


def decode_colour(msg: Any, where: str) -> np.ndarray:
    """RGB uint8 of a sensor_msgs/Image or CompressedImage (JPEG or PNG); `where` names it in errors."""
    if hasattr(msg, "format"):
        data = _bytes(msg)
        bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
        if bgr is None:
            raise VinetrainError(f"{where}: compressed image ({msg.format or 'no format'}) cannot be decoded")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    channels = COLOUR_CHANNELS.get(msg.encoding)
    if channels is None:
        raise VinetrainError(f"{where}: encoding {msg.encoding!r} is not one of {', '.join(COLOUR_CHANNELS)}")
    pixels = _pixels(msg, channels, "u1", where)
    if msg.encoding == "rgb8":
        return pixels.copy()
    return cv2.cvtColor(pixels if channels > 1 else pixels[:, :, 0], TO_RGB[msg.encoding])


def decode_depth(msg: Any, scale: float, where: str) -> np.ndarray:
    """Depth in metres (float32, 0 = no data) of a 16UC1/mono16 (units of `scale` metres) or 32FC1 Image."""
    dtype = DEPTH_DTYPES.get(msg.encoding)
    if dtype is None:
        raise VinetrainError(f"{where}: encoding {msg.encoding!r} is not a depth encoding ({', '.join(DEPTH_DTYPES)})")
    pixels = _pixels(msg, 1, dtype, where)[:, :, 0]
    if dtype == "u2":
        return (pixels.astype(np.float64) * scale).astype(np.float32)
    metres = pixels.astype(np.float32)
    # Float depth marks no data with NaN or infinity; the uint16 PNG marks it with 0.
    metres[~np.isfinite(metres) | (metres < 0)] = 0.0
    return metres
