"""Hand tracking from video (Jouaiti & Hénaff 2019, section IV.A), synthetic test videos and
frame sources (video file, image folder, camera, Pepper through NAOqi).

Names are imported lazily so that ``import cpgblocks.vision`` (and the CLI) works without
OpenCV until a tracker is actually used.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "TrackerConfig": "cpgblocks.vision.config",
    "load_config": "cpgblocks.vision.config",
    "HandTracker": "cpgblocks.vision.tracker",
    "Status": "cpgblocks.vision.tracker",
    "TrackResult": "cpgblocks.vision.tracker",
    "SyntheticConfig": "cpgblocks.vision.synthetic",
    "scenario_video": "cpgblocks.vision.synthetic",
    "write_video": "cpgblocks.vision.synthetic",
    "read_truth": "cpgblocks.vision.synthetic",
    "render_frames": "cpgblocks.vision.synthetic",
    "track_video": "cpgblocks.vision.track",
    "track_file": "cpgblocks.vision.track",
    "write_csv": "cpgblocks.vision.track",
    "FrameSourceError": "cpgblocks.vision.sources",
    "VideoFileSource": "cpgblocks.vision.sources",
    "ImageFolderSource": "cpgblocks.vision.sources",
    "CameraSource": "cpgblocks.vision.sources",
    "NaoqiCameraSource": "cpgblocks.vision.sources",
    "open_source": "cpgblocks.vision.sources",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'cpgblocks.vision' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
