"""Frame sources: a video file, an image folder, a camera index, or Pepper's camera (NAOqi).

Every source iterates :class:`Frame` objects ``(index, time_s, image)``. A frame that cannot be
decoded has ``image=None`` (the tracker reports it as ``bad_frame``); a source that cannot be
opened raises :class:`FrameSourceError`. After iteration, :attr:`status` says how it ended:
``"ok"``, ``"truncated"`` (fewer frames than the container announced) or ``"error: ..."``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cpgblocks.core.errors import CpgBlocksError, ParameterError
from cpgblocks.extras import lazy
from cpgblocks.robot.naoqi_backend import NaoqiOptions, connect_service
from cpgblocks.robot.naoqi_transport import RobotConnectionError

cv2 = lazy("vision")

__all__ = [
    "IMAGE_SUFFIXES",
    "NAOQI_COLOR_SPACES",
    "NAOQI_RESOLUTIONS",
    "CameraSource",
    "Frame",
    "FrameSourceError",
    "ImageFolderSource",
    "NaoqiCameraSource",
    "VideoFileSource",
    "open_source",
]

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm")
#: ALVideoDevice resolution codes -> (width, height): kQQVGA, kQVGA, kVGA, k4VGA.
NAOQI_RESOLUTIONS = {0: (160, 120), 1: (320, 240), 2: (640, 480), 3: (1280, 960)}
#: ALVideoDevice colour-space codes handled here -> layers: kYuv (grey), kRGB, kBGR.
NAOQI_COLOR_SPACES = {0: 1, 11: 3, 13: 3}


class FrameSourceError(CpgBlocksError):
    """A frame source that cannot be opened or read."""


class Frame(NamedTuple):
    index: int
    time_s: float
    image: np.ndarray | None  # BGR (or grey) uint8, None if undecodable


class _Source:
    fps: float = 10.0
    status: str = "ok"

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:  # pragma: no cover - overridden
        pass


class VideoFileSource(_Source):
    """Frames of a video file read with ``cv2.VideoCapture``.

    A missing file, or one OpenCV cannot open or decode a single frame of, raises
    :class:`FrameSourceError`. A file that stops early sets ``status = "truncated"``.
    """

    def __init__(self, path: str | Path, fps: float | None = None) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise FrameSourceError(f"video file {str(self.path)!r} does not exist")
        if not self.path.is_file():  # a device (/dev/null, /dev/zero), a FIFO, a socket
            raise FrameSourceError(f"video {str(self.path)!r} is not a regular file (a device "
                                   "or a pipe); expected a video file or an image folder")
        self._cap = cv2.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            self._cap.release()
            raise FrameSourceError(
                f"video file {str(self.path)!r} cannot be opened: corrupt, truncated or an "
                "unsupported format (expected e.g. an MJPG .avi)"
            )
        native = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = float(fps) if fps else (native if 0.0 < native < 1000.0 else 10.0)
        self.announced = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self.frames_read = 0
        self.status = "ok"

    def __iter__(self) -> Iterator[Frame]:
        while True:
            try:
                ok, image = self._cap.read()
            except cv2.error as exc:  # pragma: no cover - backend dependent
                self.status = f"error: {exc}"
                break
            if not ok or image is None:
                break
            yield Frame(self.frames_read, self.frames_read / self.fps, image)
            self.frames_read += 1
        if self.frames_read == 0:
            self.status = "error: no decodable frame"
            raise FrameSourceError(
                f"video file {str(self.path)!r} has no decodable frame: corrupt or truncated"
            )
        if self.announced and self.frames_read < self.announced and self.status == "ok":
            self.status = "truncated"
            log.warning(
                "video %s: %d of %d announced frames decoded (truncated or corrupt)",
                self.path,
                self.frames_read,
                self.announced,
            )

    def close(self) -> None:
        self._cap.release()


class ImageFolderSource(_Source):
    """Images of a folder in name order, at ``fps``; unreadable images give ``image=None``."""

    def __init__(self, folder: str | Path, fps: float = 10.0) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise FrameSourceError(f"image folder {str(self.folder)!r} does not exist")
        if not (isinstance(fps, (int, float)) and 0 < fps <= 1000):
            raise ParameterError(f"fps={fps!r} is not allowed: expected a number in (0, 1000]")
        self.fps = float(fps)
        self.files = sorted(p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise FrameSourceError(
                f"image folder {str(self.folder)!r} holds no image ({', '.join(IMAGE_SUFFIXES)})"
            )
        self.status = "ok"

    def __iter__(self) -> Iterator[Frame]:
        bad = 0
        for i, path in enumerate(self.files):
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                bad += 1
                log.warning("image %s cannot be decoded", path)
            yield Frame(i, i / self.fps, image)
        if bad:
            self.status = f"error: {bad} undecodable image(s)"


class CameraSource(_Source):
    """A local camera by index (``cv2.VideoCapture(index)``); ``max_frames`` bounds iteration."""

    def __init__(self, index: int = 0, fps: float = 10.0, max_frames: int | None = None) -> None:
        if not isinstance(index, int) or isinstance(index, bool) or index < 0:
            raise ParameterError(f"camera index={index!r} is not allowed: expected an int >= 0")
        self.index = index
        self.fps = float(fps)
        self.max_frames = max_frames
        self._cap = cv2.VideoCapture(index)
        if not self._cap.isOpened():
            self._cap.release()
            raise FrameSourceError(
                f"camera index {index} cannot be opened: no such device or it is busy"
            )
        self._cap.set(cv2.CAP_PROP_FPS, self.fps)
        self.status = "ok"

    def __iter__(self) -> Iterator[Frame]:
        t0 = time.monotonic()
        i = 0
        while self.max_frames is None or i < self.max_frames:
            ok, image = self._cap.read()
            if not ok:
                self.status = "error: camera stopped delivering frames"
                break
            yield Frame(i, time.monotonic() - t0, image)
            i += 1

    def close(self) -> None:
        self._cap.release()


@dataclass
class NaoqiCameraSource(_Source):
    """Pepper's camera through NAOqi ``ALVideoDevice`` with the ``qi`` package.

    ``session`` is a connected ``qi.Session``, a URL or a
    :class:`~cpgblocks.robot.naoqi_backend.NaoqiOptions`. A URL or options connect the way the
    robot back end does (:func:`~cpgblocks.robot.naoqi_backend.connect_service`): ``tcp://host:9559``,
    or ``tcps://host:9503`` (NAOqi 2.9) with the user and token from the options or from
    ``NAOQI_USER``/``NAOQI_TOKEN``, the robot's certificate verified (CA file, pinned fingerprint
    or trust on first use) before any credential is sent, and credentials never sent over plain
    ``tcp://`` unless ``insecure``. Subscribes with
    ``subscribeCamera(name, camera, resolution, color_space, fps)``, polls ``getImageRemote`` at
    ``fps`` and unsubscribes on :meth:`close`. Camera 0 is the top (front) camera; resolution 1
    is kQVGA (320x240); colour space 13 is kBGR.
    """

    session: Any
    camera: int = 0
    resolution: int = 1
    color_space: int = 13
    fps: float = 10.0
    name: str = "cpgblocks_vision"
    max_frames: int | None = None
    pace: bool = True  # wait for the next 1/fps tick between frames

    def __post_init__(self) -> None:
        if self.resolution not in NAOQI_RESOLUTIONS:
            raise ParameterError(
                f"NAOqi resolution={self.resolution!r} is not allowed: expected one of "
                f"{sorted(NAOQI_RESOLUTIONS)} ({NAOQI_RESOLUTIONS})"
            )
        if self.color_space not in NAOQI_COLOR_SPACES:
            raise ParameterError(
                f"NAOqi color_space={self.color_space!r} is not allowed: expected 0 (kYuv), "
                "11 (kRGB) or 13 (kBGR)"
            )
        if not (0 < float(self.fps) <= 30):
            raise ParameterError(f"NAOqi fps={self.fps!r} is not allowed: expected (0, 30]")
        self._own_session = False
        self._relay = None
        if isinstance(self.session, (str, NaoqiOptions)):
            opts = (self.session if isinstance(self.session, NaoqiOptions)
                    else NaoqiOptions.from_env(url=self.session))
            try:
                self.session, self._video, self._relay = connect_service(opts, "ALVideoDevice")
            except RobotConnectionError as exc:
                raise FrameSourceError(f"cannot connect to the NAOqi camera: {exc}") from None
            self._own_session = True
        try:
            if not self._own_session:
                self._video = self.session.service("ALVideoDevice")
            self._handle = self._video.subscribeCamera(
                self.name, self.camera, self.resolution, self.color_space, int(self.fps)
            )
        except RuntimeError as exc:
            self._disconnect()
            raise FrameSourceError(f"ALVideoDevice subscription failed: {exc}") from None
        self.status = "ok"

    def read(self) -> tuple[float, np.ndarray | None]:
        """One ``getImageRemote`` call: (robot timestamp in s, image or None)."""
        try:
            img = self._video.getImageRemote(self._handle)
        except RuntimeError as exc:
            raise FrameSourceError(f"ALVideoDevice.getImageRemote failed: {exc}") from None
        return _decode_alimage(img)

    def __iter__(self) -> Iterator[Frame]:
        period = 1.0 / float(self.fps)
        t_start = time.monotonic()
        i = 0
        while self.max_frames is None or i < self.max_frames:
            if self.pace:
                delay = t_start + i * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            try:
                _, image = self.read()
            except FrameSourceError as exc:
                self.status = f"error: {exc}"
                break
            yield Frame(i, i * period, image)
            i += 1

    def close(self) -> None:
        handle = getattr(self, "_handle", None)
        if handle is not None:
            try:
                self._video.unsubscribe(handle)
            except RuntimeError as exc:  # the robot may already be gone
                log.warning("ALVideoDevice.unsubscribe(%s) failed: %s", handle, exc)
            self._handle = None
        self._disconnect()

    def _disconnect(self) -> None:
        if self._own_session:
            self.session.close()
            self._own_session = False
        if self._relay is not None:
            self._relay.close()
            self._relay = None


def _decode_alimage(img) -> tuple[float, np.ndarray | None]:
    """ALImage ``[width, height, layers, colorspace, sec, usec, data, camera, ...]`` -> BGR."""
    if img is None or len(img) < 7:
        return float("nan"), None
    width, height, layers, space = (int(v) for v in img[:4])
    stamp = float(img[4]) + 1e-6 * float(img[5])
    data = img[6]
    if isinstance(data, str):  # a service that sent bytes untyped (qi turns them into text)
        log.warning("ALImage data arrived as text, not a buffer: frame dropped")
        return stamp, None
    buf = np.frombuffer(bytes(data), dtype=np.uint8)
    if buf.size != width * height * layers or layers not in (1, 3):
        log.warning(
            "ALImage of %dx%dx%d carries %d bytes: frame dropped", width, height, layers, buf.size
        )
        return stamp, None
    image = buf.reshape(height, width, layers) if layers == 3 else buf.reshape(height, width)
    if space == 11:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    return stamp, image


def open_source(spec: str | Path | int, fps: float | None = None) -> _Source:
    """A source from a spec: an int (camera index), a folder (images) or a file (video)."""
    if isinstance(spec, int):
        return CameraSource(spec, fps or 10.0)
    path = Path(spec)
    if path.is_dir():
        return ImageFolderSource(path, fps or 10.0)
    return VideoFileSource(path, fps)
