"""The camera stage: which intrinsics the pipeline uses for a stream.

The camera model itself (intrinsics, OpenCV distortion, FileStorage YAML, point undistortion)
is :class:`glintmarkers.optics.Camera`; this module only decides which one applies to a stream
of frames of a given size. Frames are never undistorted as images: the stages work on raw pixels
and only the points that need it (glint centres for the pose) go through
:meth:`~glintmarkers.optics.Camera.undistort_points`.
"""

from __future__ import annotations

import os
from dataclasses import replace

from glintmarkers.optics import Camera


def load_camera(path: str | os.PathLike[str] | None) -> Camera | None:
    """The calibration in an OpenCV YAML/JSON file (``camera_matrix``, ...), or ``None`` without one."""
    return None if path is None else Camera.from_yaml(path)


def camera_for_frames(camera: Camera | None, width: int, height: int) -> Camera:
    """The camera for frames of ``width`` × ``height`` pixels.

    Without a calibration, the paper prototype's 4K eye camera scaled to the frame size; a
    calibration made at another resolution (a downscaled recording) is scaled to fit; one that
    gives no image size (``camera_matrix`` alone) is taken to be made at the frames' size.
    """
    if camera is None:
        return Camera.paper_default().scaled(width, height)
    if not camera.size_known:
        return replace(camera, width=width, height=height, size_known=True)
    if (camera.width, camera.height) != (width, height):
        return camera.scaled(width, height)
    return camera
