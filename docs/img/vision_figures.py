"""Regenerate the figures of docs/vision.md (small PNGs, < 100 kB each).

    .venv/bin/python docs/img/vision_figures.py

``vision_frame.png``: a synthetic 320x240 camera frame of the ``amplitude`` interaction (skin
hand, black sleeve, white robot hand; sensor noise at std 1 instead of 3 to keep the PNG
small) with the tracker's centroid (green cross)
and the ground truth (red circle). ``vision_mask.png``: the foreground mask of the same frame
after background subtraction, white removal and opening/closing.
"""

from __future__ import annotations

from pathlib import Path

import cv2

from cpgblocks.scenarios import ScenarioOptions
from cpgblocks.vision.synthetic import SyntheticConfig, render_frames
from cpgblocks.vision.tracker import HandTracker

HERE = Path(__file__).resolve().parent
FRAME_INDEX = 14


def main() -> None:
    opts = ScenarioOptions(duration=4.0, t_change=2.0, seed=2)
    pairs = list(
        render_frames(
            "amplitude", opts, SyntheticConfig(size=(320, 240), noise_std=1.0, hidden_intervals=())
        )
    )
    tracker = HandTracker(keep_mask=True)
    tracker.learn_background([f for f, _ in pairs[::4]])
    for frame, _ in pairs[: FRAME_INDEX + 1]:
        res = tracker.process(frame)
    truth = pairs[FRAME_INDEX][1]
    shown = frame.copy()
    tx, ty = round(truth["px_x"]), round(truth["px_y"])
    cv2.circle(shown, (tx, ty), 6, (0, 0, 255), 1, cv2.LINE_AA)
    cv2.drawMarker(shown, (round(res.px_x), round(res.px_y)), (0, 255, 0), cv2.MARKER_CROSS, 9)
    label = f"x={res.x:+.2f} y={res.y:+.2f} {res.status}"
    cv2.putText(shown, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (230, 230, 230), 1)
    cv2.imwrite(str(HERE / "vision_frame.png"), shown, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    cv2.imwrite(str(HERE / "vision_mask.png"), tracker.last_mask, [cv2.IMWRITE_PNG_COMPRESSION, 9])


if __name__ == "__main__":
    main()
