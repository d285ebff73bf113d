"""A stand-in for Pepper's ``ALVideoDevice``: a ``qi`` service that serves frames of a video file.

It speaks the part of the NAOqi API that :class:`cpgblocks.vision.sources.NaoqiCameraSource`
uses (``subscribeCamera``, ``getImageRemote``, ``unsubscribe``), on a standalone ``qi`` session
listening on loopback, so the robot path can be tested without a robot::

    with serve_video_device("clip.avi") as url:
        with NaoqiCameraSource(url, pace=False, max_frames=50) as cam:
            for frame in cam: ...
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from cpgblocks.extras import lazy
from cpgblocks.vision.sources import NAOQI_COLOR_SPACES, NAOQI_RESOLUTIONS, VideoFileSource

cv2 = lazy("vision")
qi = lazy("naoqi")

__all__ = ["FakeVideoDevice", "serve_video_device"]

log = logging.getLogger(__name__)

#: getImageRemote's ALImage as a typed qi tuple (the data field is a raw buffer).
ALIMAGE_SIGNATURE = "(iiiiiiriffff)"


class FakeVideoDevice:
    """Serves the frames of ``video`` (looping) to ALVideoDevice subscribers, one per call."""

    def __init__(self, video: str | Path, loop: bool = True) -> None:
        with VideoFileSource(video) as src:
            self._frames = [f.image for f in src if f.image is not None]
        self._loop = loop
        self._lock = threading.Lock()
        self._subs: dict[str, dict] = {}
        self._t0 = time.time()

    def subscribeCamera(self, name, cameraIndex, resolution, colorSpace, fps):
        resolution, colorSpace = int(resolution), int(colorSpace)
        if resolution not in NAOQI_RESOLUTIONS:
            raise RuntimeError(f"subscribeCamera: unsupported resolution {resolution}")
        if colorSpace not in NAOQI_COLOR_SPACES:
            raise RuntimeError(f"subscribeCamera: unsupported colour space {colorSpace}")
        with self._lock:
            handle = f"{name}_{len(self._subs)}"
            self._subs[handle] = {
                "camera": int(cameraIndex),
                "resolution": resolution,
                "space": colorSpace,
                "next": 0,
            }
        return handle

    def unsubscribe(self, handle):
        with self._lock:
            return self._subs.pop(str(handle), None) is not None

    @qi.bind(returnType=ALIMAGE_SIGNATURE)
    def getImageRemote(self, handle):
        with self._lock:
            sub = self._subs.get(str(handle))
            if sub is None:
                raise RuntimeError(f"getImageRemote: unknown subscriber {handle!r}")
            k = sub["next"]
            sub["next"] = k + 1
        if k >= len(self._frames):
            if not self._loop:
                raise RuntimeError("getImageRemote: end of video")
            k %= len(self._frames)
        image = self._frames[k]
        width, height = NAOQI_RESOLUTIONS[sub["resolution"]]
        if image.shape[1] != width or image.shape[0] != height:
            image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
        if sub["space"] == 11:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        elif sub["space"] == 0:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        layers = 1 if image.ndim == 2 else 3
        stamp = time.time() - self._t0
        sec = int(stamp)
        return (
            width,
            height,
            layers,
            sub["space"],
            sec,
            int((stamp - sec) * 1e6),
            np.ascontiguousarray(image).tobytes(),
            sub["camera"],
            0.0,
            0.0,
            0.0,
            0.0,
        )


@contextlib.contextmanager
def serve_video_device(video: str | Path, loop: bool = True) -> Iterator[str]:
    """Run a standalone ``qi`` session on 127.0.0.1 with ``ALVideoDevice``; yield its URL."""
    device = FakeVideoDevice(video, loop)
    session = qi.Session()
    session.listenStandalone("tcp://127.0.0.1:0")
    service_id = session.registerService("ALVideoDevice", device)
    try:
        yield session.endpoints()[0]
    finally:
        with contextlib.suppress(RuntimeError):
            session.unregisterService(service_id)
        session.close()
