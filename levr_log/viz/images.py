"""Camera messages → pixel arrays (foxglove CompressedImage or RawImage)."""

from __future__ import annotations

import cv2
import numpy as np
from google.protobuf.message import Message

RAW_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc1": 1, "8uc3": 3}


def raw_to_array(msg: Message) -> np.ndarray | None:
    """A foxglove.RawImage as (H, W, C) RGB(A) or (H, W) mono uint8; None for encodings not handled."""
    enc = msg.encoding.lower()
    channels = RAW_CHANNELS.get(enc)
    if channels is None or msg.height == 0 or msg.width == 0:
        return None
    step = msg.step or msg.width * channels
    arr = np.frombuffer(msg.data, np.uint8)[: msg.height * step].reshape(msg.height, step)
    arr = arr[:, : msg.width * channels].reshape(msg.height, msg.width, channels)
    if enc.startswith("bgr"):
        arr = arr[..., [2, 1, 0, 3][:channels]]
    return arr[..., 0] if channels == 1 else arr


def decode_rgb(schema_name: str, msg: Message) -> np.ndarray | None:
    """Any camera message as (H, W, 3) RGB uint8; None when it cannot be decoded."""
    if schema_name.endswith("CompressedImage"):
        img = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        return None if img is None else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    arr = raw_to_array(msg)
    if arr is None:
        return None
    if arr.ndim == 2:
        return np.repeat(arr[..., None], 3, axis=2)
    return np.ascontiguousarray(arr[..., :3])


def media_type(fmt: str) -> str | None:
    return {"png": "image/png", "jpeg": "image/jpeg", "jpg": "image/jpeg"}.get(fmt.lower())
