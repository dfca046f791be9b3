"""Lossless frame storage: tuned PNG in `foxglove.CompressedImage`, or `foxglove.RawImage`
(rgb8) left to the MCAP chunk's zstd.

Measured on 320×240 frames with sensor-like noise (benchmarks/b1_capture.py, README "Capture"):
PNG at level 1 with the UP filter and Huffman-only coding is the cheapest PNG that still
compresses (the zlib match search buys nothing on noise); raw + zstd is cheaper still in CPU
and larger on disk.
"""

from __future__ import annotations

import cv2
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

PNG = "png"
RAW = "raw"
CODECS = (PNG, RAW)

PNG_PARAMS = [
    cv2.IMWRITE_PNG_COMPRESSION, 1,
    cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP,
    cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
]


def encode_png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), PNG_PARAMS)
    if not ok:
        raise ValueError(f"PNG encoding failed for a {rgb.shape} {rgb.dtype} image")
    return buf.tobytes()


def image_message(camera: str, rgb: np.ndarray, stamp_ns: int, codec: str, data: bytes | None = None):
    """The message storing `rgb` losslessly; `data` reuses an already encoded payload."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"camera {camera}: expected H×W×3 uint8 RGB, got {rgb.shape} {rgb.dtype}")
    if codec == PNG:
        msg = CompressedImage(frame_id=camera, format="png", data=data if data is not None else encode_png(rgb))
    elif codec == RAW:
        h, w, _ = rgb.shape
        msg = RawImage(frame_id=camera, width=w, height=h, encoding="rgb8", step=w * 3,
                       data=data if data is not None else np.ascontiguousarray(rgb).tobytes())
    else:
        raise ValueError(f"codec must be one of {CODECS}, not {codec!r}")
    msg.timestamp.FromNanoseconds(stamp_ns)
    return msg


def decode_image(msg: CompressedImage | RawImage) -> np.ndarray:
    """H×W×3 uint8 RGB from either stored form."""
    if isinstance(msg, RawImage):
        if msg.encoding != "rgb8":
            raise ValueError(f"RawImage encoding {msg.encoding!r} is not rgb8")
        rows = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)
        return rows[:, : msg.width * 3].reshape(msg.height, msg.width, 3)
    bgr = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"cannot decode a {msg.format!r} image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
