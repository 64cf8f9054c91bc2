"""The LCM messages between the robot side and the controller side, as plain Python.

Every message is one of Drake's own types (the `drake` lcmtypes the wheel ships), so
Drake's iiwa driver, its tools (lcm-spy, the LCM logger) and a real camera's publisher
speak them too:
  IIWA_STATUS / IIWA_COMMAND   lcmt_iiwa_status / lcmt_iiwa_command (Drake's iiwa driver)
  the camera's channel         lcmt_image_array with one depth image
  SRS_* (between srs-drake's own processes)  lcmt_scope: utime and a flat vector

Depth images: 32-bit float metres (Drake's ImageDepth32F) or 16-bit unsigned millimetres
(what most depth cameras publish), zlib-compressed or not; 0 (or non-finite, or 65535 in
millimetres) reads as "no return". The simulated camera sends uint16 millimetres,
compressed (uncompressed 640x480 float frames are 1.2 MB and most are lost over UDP
multicast; millimetres compress in half the time of floats).
"""

from __future__ import annotations

import zlib

import numpy as np
from drake import lcmt_header, lcmt_iiwa_command, lcmt_image, lcmt_image_array, lcmt_scope

# From the perception process to the command loop: the reaction; back: the pose command.
REACTION_CHANNEL = "SRS_REACTION"
POSE_COMMAND_CHANNEL = "SRS_POSE_COMMAND"


class MessageError(ValueError):
    """A message that cannot be used; the text is one line naming what is wrong."""


def encode_depth(
    depth: np.ndarray,
    utime: int,
    frame_name: str = "depth",
    level: int = 1,
    millimetres: bool = False,
):
    """An lcmt_image_array holding one depth image (float32 metres in), zlib-compressed:
    as float32 metres, or with millimetres=True as uint16 millimetres (half the bytes,
    what depth cameras send; 0 stays "no return")."""
    depth = np.asarray(depth, np.float32)
    h, w = depth.shape
    if millimetres:
        z = np.where(np.isfinite(depth), depth, 0.0) * 1000.0
        pixels = np.clip(np.rint(z), 0, 65534).astype("<u2")
        channel, size = lcmt_image.CHANNEL_TYPE_UINT16, 2
    else:
        pixels = np.ascontiguousarray(depth, dtype="<f4")
        channel, size = lcmt_image.CHANNEL_TYPE_FLOAT32, 4
    image = lcmt_image()
    image.header = lcmt_header()
    image.header.utime = int(utime)
    image.header.frame_name = frame_name
    image.width, image.height = w, h
    image.row_stride = size * w
    image.bigendian = False
    image.pixel_format = lcmt_image.PIXEL_FORMAT_DEPTH
    image.channel_type = channel
    image.compression_method = lcmt_image.COMPRESSION_METHOD_ZLIB
    image.data = zlib.compress(pixels.tobytes(), level)
    image.size = len(image.data)
    msg = lcmt_image_array()
    msg.header = lcmt_header()
    msg.header.utime = int(utime)
    msg.header.frame_name = frame_name
    msg.num_images = 1
    msg.images = [image]
    return msg


def decode_depth(msg, width: int, height: int) -> np.ndarray:
    """The depth image (height, width) of an lcmt_image_array in metres, 0 = no return;
    MessageError if it holds no depth image of that size and a known encoding."""
    depth = [im for im in msg.images if im.pixel_format == lcmt_image.PIXEL_FORMAT_DEPTH]
    if not depth:
        raise MessageError(f"the image array holds no depth image ({msg.num_images} images)")
    im = depth[0]
    if (im.width, im.height) != (width, height):
        raise MessageError(
            f"the depth image is {im.width}x{im.height}, the camera section says {width}x{height}"
        )
    kinds = {
        lcmt_image.CHANNEL_TYPE_FLOAT32: ("f4", 4, 1.0),
        lcmt_image.CHANNEL_TYPE_UINT16: ("u2", 2, 1e-3),
    }
    if im.channel_type not in kinds:
        raise MessageError(f"depth channel type {im.channel_type} (not float32 or uint16)")
    dtype, size, scale = kinds[im.channel_type]
    data = bytes(im.data)
    if im.compression_method == lcmt_image.COMPRESSION_METHOD_ZLIB:
        try:
            data = zlib.decompress(data)
        except zlib.error as e:
            raise MessageError(f"the depth image does not decompress: {e}") from None
    elif im.compression_method != lcmt_image.COMPRESSION_METHOD_NOT_COMPRESSED:
        raise MessageError(f"depth compression method {im.compression_method} (not zlib/none)")
    stride = im.row_stride or size * width
    if stride < size * width or len(data) < stride * height:
        raise MessageError(f"the depth image has {len(data)} bytes, not {stride * height}")
    order = ">" if im.bigendian else "<"
    rows = np.frombuffer(data, np.uint8, stride * height).reshape(height, stride)
    z = rows[:, : size * width].copy().view(order + dtype).reshape(height, width)
    if dtype == "u2":
        z = np.where(z == 65535, 0, z)
    z = z.astype(np.float32) * np.float32(scale)
    z[~np.isfinite(z)] = 0.0
    return z


def scope_message(utime: int, values) -> lcmt_scope:
    msg = lcmt_scope()
    msg.utime = int(utime)
    msg.value = [float(x) for x in values]
    msg.size = len(msg.value)
    return msg


def iiwa_command(utime: int, position, torque=None) -> lcmt_iiwa_command:
    msg = lcmt_iiwa_command()
    msg.utime = int(utime)
    msg.joint_position = [float(x) for x in position]
    msg.num_joints = len(msg.joint_position)
    msg.joint_torque = [] if torque is None else [float(x) for x in torque]
    msg.num_torques = len(msg.joint_torque)
    return msg
