"""The fields of the messages every step carries, read off their CDR bytes without rclpy.

A node's subscription to one of these types takes the serialized message (``raw=True``) and
the decoders of :mod:`mp_msgs_py.conversions` read a :func:`view` of it: plain objects with
the message's own attribute paths (``msg.pose.pose.position.x``) and the values rclpy would
give, of its types (float64 to the bit, ``int``, ``str``, a float64 ``numpy`` array for a
fixed double array, an ``array.array`` for ``int32[]``). rclpy builds a Python object per
nested message and converts every field (some 50 us for an Odometry on these machines); this
reads them in a few struct calls.

The format is plain CDR (OMG DDS-XTypes XCDR version 1, which ROS 2's middlewares use for
its types): a 4-byte encapsulation header, then each field aligned to its own size counted
from the end of that header, a string as a uint32 length (its NUL included) and its bytes,
a sequence as a uint32 count and its elements. Only little-endian CDR is read here; any
other encapsulation, or bytes that do not parse, give None and the caller deserializes the
message with rclpy (which then says what is wrong, as before).
"""

from array import array
import struct
import sys
from types import SimpleNamespace as _Fields
from typing import Any, Callable, Optional

from geometry_msgs.msg import PoseArray, PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry
import numpy as np
from std_msgs.msg import Header, Int32MultiArray

_LITTLE_ENDIAN_CDR = b'\x00\x01'
"""The encapsulation identifier of little-endian plain CDR (its 2 option bytes follow)."""
_START = 4
"""Where the payload starts: alignment counts from here."""

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_POSE = struct.Struct('<7d')
_VECTORS = struct.Struct('<6d')
_U32_PAIR = struct.Struct('<II')
_COVARIANCE = 36


def _align(at: int, size: int) -> int:
    return _START + (-(-(at - _START) // size)) * size


def _string(data: bytes, at: int) -> tuple[str, int]:
    """Return the string at ``at`` (aligned to 4 here) and the offset after it."""
    at = _align(at, 4)
    (n,), at = _U32.unpack_from(data, at), at + 4
    if n == 0 or at + n > len(data):
        raise ValueError('string runs past the message')
    raw = data[at:at + n]
    # rclpy reads a string up to its first NUL (its own writer ends it with one, another
    # writer may not), as UTF-8 with replacement characters.
    cut = raw.find(0)
    return (raw if cut < 0 else raw[:cut]).decode('utf-8', 'replace'), at + n


def _header(data: bytes, at: int) -> tuple[_Fields, int]:
    at = _align(at, 4)
    sec, nanosec = _STAMP.unpack_from(data, at)
    frame_id, at = _string(data, at + 8)
    return _Fields(stamp=_Fields(sec=sec, nanosec=nanosec), frame_id=frame_id), at


def _pose(data: bytes, at: int) -> tuple[_Fields, int]:
    at = _align(at, 8)
    px, py, pz, qx, qy, qz, qw = _POSE.unpack_from(data, at)
    return _Fields(position=_Fields(x=px, y=py, z=pz),
                   orientation=_Fields(x=qx, y=qy, z=qz, w=qw)), at + _POSE.size


def _twist(data: bytes, at: int) -> tuple[_Fields, int]:
    at = _align(at, 8)
    lx, ly, lz, ax, ay, az = _VECTORS.unpack_from(data, at)
    return _Fields(linear=_Fields(x=lx, y=ly, z=lz),
                   angular=_Fields(x=ax, y=ay, z=az)), at + _VECTORS.size


def _covariance(data: bytes, at: int) -> tuple[np.ndarray, int]:
    at = _align(at, 8)
    # A copy, as rclpy's own array is (a view would keep the whole message alive).
    return np.frombuffer(data, '<f8', _COVARIANCE, at).astype(np.float64), at + 8 * _COVARIANCE


def _read_header(data: bytes) -> _Fields:
    return _header(data, _START)[0]


def _read_twist(data: bytes) -> _Fields:
    twist, _ = _twist(data, _START)
    return twist


def _read_odometry(data: bytes) -> _Fields:
    header, at = _header(data, _START)
    child_frame_id, at = _string(data, at)
    pose, at = _pose(data, at)
    pose_cov, at = _covariance(data, at)
    twist, at = _twist(data, at)
    twist_cov, at = _covariance(data, at)
    return _Fields(header=header, child_frame_id=child_frame_id,
                   pose=_Fields(pose=pose, covariance=pose_cov),
                   twist=_Fields(twist=twist, covariance=twist_cov))


def _read_poses(data: bytes) -> _Fields:
    header, at = _header(data, _START)
    at = _align(at, 4)
    (n,), at = _U32.unpack_from(data, at), at + 4
    if n * _POSE.size > len(data) - at:
        raise ValueError('sequence runs past the message')
    poses = []
    for _ in range(n):
        pose, at = _pose(data, at)
        poses.append(pose)
    return _Fields(header=header, poses=poses)


def _read_pose_with_covariance(data: bytes) -> _Fields:
    header, at = _header(data, _START)
    pose, at = _pose(data, at)
    cov, at = _covariance(data, at)
    return _Fields(header=header, pose=_Fields(pose=pose, covariance=cov))


def _read_int32_array(data: bytes) -> _Fields:
    at = _align(_START, 4)
    (dims,), at = _U32.unpack_from(data, at), at + 4
    if dims * 12 > len(data) - at:
        raise ValueError('sequence runs past the message')
    dim = []
    for _ in range(dims):
        label, at = _string(data, at)
        at = _align(at, 4)
        size, stride = _U32_PAIR.unpack_from(data, at)
        at += 8
        dim.append(_Fields(label=label, size=size, stride=stride))
    (offset,), at = _U32.unpack_from(data, _align(at, 4)), _align(at, 4) + 4
    (n,), at = _U32.unpack_from(data, at), at + 4
    if 4 * n > len(data) - at:
        raise ValueError('sequence runs past the message')
    values = array('i', data[at:at + 4 * n])  # rclpy's own type for an int32[] field
    if sys.byteorder != 'little':
        values.byteswap()
    return _Fields(layout=_Fields(dim=dim, data_offset=offset), data=values)


_READERS: dict[type, Callable[[bytes], _Fields]] = {
    Header: _read_header,
    Twist: _read_twist,
    Odometry: _read_odometry,
    PoseArray: _read_poses,
    PoseWithCovarianceStamped: _read_pose_with_covariance,
    Int32MultiArray: _read_int32_array,
}
"""The types read here (their nodes' subscriptions take them serialized)."""


def readable(msg_type: type) -> bool:
    """Return whether :func:`view` reads messages of ``msg_type``."""
    return msg_type in _READERS


def view(data: bytes, msg_type: type) -> Optional[Any]:
    """Return the fields of the serialized ``msg_type`` message ``data``, or None.

    None when the type is not one read here, the bytes are not little-endian CDR, or they
    do not parse (too short): the caller then deserializes them with rclpy.
    """
    reader = _READERS.get(msg_type)
    if reader is None or data[:2] != _LITTLE_ENDIAN_CDR:
        return None
    try:
        return reader(data)
    except (struct.error, ValueError):
        return None
