"""Camera sources behind one interface (OpenCV device, video file) and their runner.

Simulated cameras are not sources: a sim session logs the scene's state and `levr render` draws
the frames afterwards, on simulation time (levr_log/render/).
"""

from levr_log.capture.cameras.camera import CameraConfig, CameraSource, Frame
from levr_log.capture.cameras.opencv import OpenCVCameraConfig
from levr_log.capture.cameras.runner import CameraRunner
from levr_log.capture.cameras.spec import parse_camera_spec
from levr_log.capture.cameras.video import VideoCameraConfig
from levr_log.log.images import CODECS, PNG, RAW, decode_image, image_message

__all__ = [
    "CODECS",
    "PNG",
    "RAW",
    "CameraConfig",
    "CameraRunner",
    "CameraSource",
    "Frame",
    "OpenCVCameraConfig",
    "VideoCameraConfig",
    "decode_image",
    "image_message",
    "parse_camera_spec",
]
