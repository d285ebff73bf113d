"""Synthetic camera video with ground truth, driven by the scenario generators.

Reproduces the paper's setup (Jouaiti & Hénaff 2019, section IV.A): a dark backdrop, a
skin-coloured hand at the end of a black sleeve, and Pepper's white hand in view. Each frame has
sensor noise and lighting flicker; the white robot hand mirrors the human motion with a delay;
the hand is hidden during ``hidden_intervals`` and on a fraction ``options.dropout`` of frames.

The hand is a point-symmetric blob centred on the ground-truth position, so the centroid of its
pixels is the ground truth. Positions map to pixels with
:func:`cpgblocks.vision.geometry.to_pixels`.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cpgblocks.core.atomic import atomic_path
from cpgblocks.core.errors import CpgBlocksError, ParameterError
from cpgblocks.extras import lazy
from cpgblocks.scenarios import ScenarioOptions, hand_trajectory
from cpgblocks.vision.geometry import to_pixels

cv2 = lazy("vision")

__all__ = [
    "SIZES",
    "TRUTH_COLUMNS",
    "SyntheticConfig",
    "read_truth",
    "render_frames",
    "scenario_video",
    "write_video",
]

#: Resolutions of the synthetic suite (Pepper's cameras deliver 320x240 and 640x480).
SIZES: tuple[tuple[int, int], ...] = ((320, 240), (640, 480))
TRUTH_COLUMNS = ("frame", "time_s", "x", "y", "px_x", "px_y", "visible", "robot_px_x", "robot_px_y")
_SHIFT = 4  # sub-pixel bits for cv2 drawing
_BANK, _PAD = 4, 16  # noise bank: frames, and the margin giving random offsets
_SUBSAMPLES = 8  # hand positions averaged over one exposure (motion blur)


@dataclass(frozen=True)
class SyntheticConfig:
    """Rendering options; levels in 0..255, sizes as fractions of the frame height."""

    size: tuple[int, int] = (320, 240)
    background_level: float = 20.0
    background_texture: float = 6.0  # amplitude of a static low-frequency pattern
    noise_std: float = 3.0  # sensor noise (grey levels, per pixel and channel)
    flicker: float = 0.05  # relative std of the per-frame lighting gain
    hand_color: tuple[int, int, int] = (95, 135, 205)  # BGR skin
    hand_radii: tuple[float, float] = (0.055, 0.075)  # half-width, half-height / frame height
    sleeve_level: float = 30.0  # black sleeve (below the tracker threshold)
    robot_hand: bool = True
    robot_delay_s: float = 0.5
    robot_color: tuple[int, int, int] = (235, 235, 235)
    hidden_intervals: tuple[tuple[float, float], ...] = ()  # (t0, t1) spans without the hand
    exposure_s: float = 0.03  # motion blur: the hand is averaged over this exposure (s)
    edge_margin: float = 0.2
    codec: str = "MJPG"
    quality: int = 95

    def __post_init__(self) -> None:
        if self.size not in SIZES and not (
            isinstance(self.size, tuple)
            and len(self.size) == 2
            and all(isinstance(v, int) and 32 <= v <= 4096 for v in self.size)
        ):
            raise ParameterError(
                f"SyntheticConfig.size={self.size!r} is not allowed: expected (width, height) "
                f"integers in [32, 4096], e.g. {SIZES}"
            )
        for name in ("background_level", "noise_std", "sleeve_level", "background_texture"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 255):
                raise ParameterError(
                    f"SyntheticConfig.{name}={v!r} is not allowed: expected a number in [0, 255]"
                )
        if not (0.0 <= self.flicker <= 0.5):
            raise ParameterError(
                f"SyntheticConfig.flicker={self.flicker!r} is not allowed: expected [0, 0.5]"
            )
        if not (0.0 <= self.exposure_s <= 0.2):
            raise ParameterError(
                f"SyntheticConfig.exposure_s={self.exposure_s!r} is not allowed: expected "
                "[0, 0.2] s"
            )
        if not (0.0 <= self.robot_delay_s <= 10.0):
            raise ParameterError(
                f"SyntheticConfig.robot_delay_s={self.robot_delay_s!r} is not allowed: "
                "expected [0, 10] s"
            )
        if len(self.codec) != 4:
            raise ParameterError(
                f"SyntheticConfig.codec={self.codec!r} is not allowed: expected a FOURCC "
                "such as 'MJPG' or 'FFV1'"
            )


def _blob(center: tuple[float, float], radii: tuple[float, float], angle: float) -> np.ndarray:
    """Point-symmetric hand outline (an ellipse with four knuckle bumps), fixed-point coords."""
    phi = np.linspace(0.0, 2.0 * np.pi, 72, endpoint=False)
    r = 1.0 + 0.06 * np.cos(4.0 * phi)
    ex, ey = radii[0] * r * np.cos(phi), radii[1] * r * np.sin(phi)
    ca, sa = math.cos(angle), math.sin(angle)
    xs = center[0] + ca * ex - sa * ey
    ys = center[1] + sa * ex + ca * ey
    return np.round(np.stack([xs, ys], axis=1) * (1 << _SHIFT)).astype(np.int32)


def _draw_blurred(frame, xs, ys, radii, angle, color) -> None:
    """Composite the hand averaged over the sub-positions ``xs, ys`` (motion blur), in a ROI."""
    height, width = frame.shape[:2]
    pad = 1.2 * max(radii) + 2
    x0, x1 = max(0, int(np.min(xs) - pad)), min(width, int(np.max(xs) + pad) + 1)
    y0, y1 = max(0, int(np.min(ys) - pad)), min(height, int(np.max(ys) + pad) + 1)
    if x1 <= x0 or y1 <= y0:
        return
    alpha = np.zeros((y1 - y0, x1 - x0), np.float32)
    layer = np.zeros((y1 - y0, x1 - x0), np.uint8)
    for x, y in zip(xs, ys, strict=True):
        layer[:] = 0
        cv2.fillPoly(layer, [_blob((x - x0, y - y0), radii, angle)], 255, cv2.LINE_AA, _SHIFT)
        alpha += layer
    alpha *= 1.0 / (255.0 * len(xs))
    roi = frame[y0:y1, x0:x1].astype(np.float32)
    roi += alpha[:, :, None] * (np.asarray(color, np.float32) - roi)
    frame[y0:y1, x0:x1] = np.clip(np.rint(roi), 0, 255).astype(np.uint8)


def _background(size: tuple[int, int], cfg: SyntheticConfig) -> np.ndarray:
    width, height = size
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    pattern = np.sin(xx / width * 5.0 + 0.7) * np.cos(yy / height * 3.0 - 0.4)
    bg = cfg.background_level + cfg.background_texture * pattern
    return np.repeat(bg[:, :, None], 3, axis=2).astype(np.float32)


def render_frames(
    name: str,
    options: ScenarioOptions | None = None,
    config: SyntheticConfig | None = None,
) -> Iterator[tuple[np.ndarray, dict]]:
    """Yield ``(bgr_frame, truth_row)`` for each camera frame of scenario ``name``.

    ``truth_row`` has the keys of :data:`TRUTH_COLUMNS`; ``x, y`` is the drawn hand position
    (scenario trajectory plus ``options.noise``), also when the hand is hidden. Position noise
    and drop-outs use the same random draws as
    :func:`~cpgblocks.scenarios.camera_samples` with the same options: the video
    shows its positions, and the hand is absent exactly on its undetected frames (plus any
    ``config.hidden_intervals``).
    """
    options = options if options is not None else ScenarioOptions()
    config = config if config is not None else SyntheticConfig()
    size = config.size
    width, height = size
    fps = float(options.camera_fps)
    n = max(1, int(math.floor(options.duration * fps + 1e-9)))
    times = np.arange(n) / fps
    rng = np.random.default_rng(options.seed)
    f_h, f_v = hand_trajectory(name, times, options)
    if options.noise > 0:
        f_h = np.clip(f_h + rng.normal(0.0, options.noise, n), -1.0, 1.0)
        f_v = np.clip(f_v + rng.normal(0.0, options.noise, n), -1.0, 1.0)
    px, py = to_pixels(f_h, f_v, size, config.edge_margin)
    blur_px = _exposure_positions(name, times, options, config, f_h, f_v)
    r_h, r_v = hand_trajectory(name, times - config.robot_delay_s, options)
    rpx, rpy = to_pixels(-0.8 * r_h, 0.35 * r_v - 0.55, size, config.edge_margin)
    visible = _visible(times, options, config, rng)
    gains = 1.0 + config.flicker * (
        0.6 * np.sin(2 * np.pi * 0.7 * times) + 0.4 * rng.standard_normal(n)
    )
    bg = _background(size, config)
    radii = (config.hand_radii[0] * height, config.hand_radii[1] * height)
    robot_radii = (0.8 * radii[0], 0.6 * radii[1])
    bank = _noise_bank(rng, config) if config.noise_std > 0 else None
    for k in range(n):
        gain = float(gains[k])
        frame = cv2.convertScaleAbs(bg, alpha=gain)  # bg >= 0: saturating scale to uint8
        if config.robot_hand:
            cv2.fillPoly(
                frame,
                [_blob((rpx[k], rpy[k]), robot_radii, 0.0)],
                tuple(min(255, round(c * gain)) for c in config.robot_color),
                cv2.LINE_AA,
                _SHIFT,
            )
        if visible[k]:
            blur = None if blur_px is None else (blur_px[0][k], blur_px[1][k])
            _draw_hand(frame, config, float(times[k]), (px[k], py[k]), radii, gain, blur)
        if bank is not None:  # saturating uint8 add of the positive, subtract of the negative part
            j, dy, dx = (int(v) for v in rng.integers(0, (len(bank[0]), _PAD, _PAD)))
            window = (j, slice(dy, dy + height), slice(dx, dx + width))
            frame = cv2.subtract(cv2.add(frame, bank[0][window]), bank[1][window])
        row = {
            "frame": k,
            "time_s": float(times[k]),
            "x": float(f_h[k]),
            "y": float(f_v[k]),
            "px_x": float(px[k]),
            "px_y": float(py[k]),
            "visible": int(visible[k]),
            "robot_px_x": float(rpx[k]) if config.robot_hand else float("nan"),
            "robot_px_y": float(rpy[k]) if config.robot_hand else float("nan"),
        }
        yield frame, row


def _exposure_positions(name, times, options, config, f_h, f_v):
    """The hand's pixel positions over each frame's exposure (sub-positions centred on the
    frame time, with the frame's position jitter), or None without motion blur."""
    if not config.exposure_s > 0:
        return None
    offsets = (np.arange(_SUBSAMPLES) + 0.5) / _SUBSAMPLES - 0.5
    sub_t = times[:, None] + config.exposure_s * offsets[None, :]
    s_h, s_v = hand_trajectory(name, sub_t, options)
    base_h, base_v = hand_trajectory(name, times, options)
    s_h = s_h + (f_h - base_h)[:, None]  # the same position jitter for the whole exposure
    s_v = s_v + (f_v - base_v)[:, None]
    return to_pixels(s_h, s_v, config.size, config.edge_margin)


def _visible(times, options, config, rng) -> np.ndarray:
    """Whether the hand shows in each frame: not in a hidden interval nor a drop-out."""
    n = len(times)
    visible = np.ones(n, dtype=bool)
    for t0, t1 in config.hidden_intervals:
        visible &= ~((times >= t0) & (times < t1))
    n_drop = int(round(options.dropout * n))
    if n_drop:
        visible[rng.choice(n, size=n_drop, replace=False)] = False
    return visible


def _noise_bank(rng, config) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian sensor noise as a small bank of frames (positive and negative parts as uint8)
    whose random windows are added to the frames."""
    width, height = config.size
    shape = (_BANK, height + _PAD, width + _PAD, 3)
    noise = np.round(rng.standard_normal(shape, dtype=np.float32) * config.noise_std)
    noise = np.clip(noise, -255, 255)
    return np.maximum(noise, 0).astype(np.uint8), np.maximum(-noise, 0).astype(np.uint8)


def _draw_hand(frame, config, time_s: float, at, radii, gain: float, blur) -> None:
    """The sleeve and the hand at pixel position ``at`` (``blur``: its exposure positions)."""
    width, height = config.size
    angle = 0.15 * math.sin(2 * math.pi * 0.3 * time_s)
    elbow = (at[0] + 0.35 * width, height + radii[1] * 2)
    sleeve = round(config.sleeve_level * gain)
    sleeve_w = max(2, int(round(0.9 * radii[0])))
    cv2.line(frame, (int(at[0]), int(at[1] + radii[1])), (int(elbow[0]), int(elbow[1])),
             (sleeve, sleeve, sleeve), sleeve_w * 2, cv2.LINE_AA)
    color = tuple(min(255, round(c * gain)) for c in config.hand_color)
    if blur is None:
        cv2.fillPoly(frame, [_blob(at, radii, angle)], color, cv2.LINE_AA, _SHIFT)
    else:
        _draw_blurred(frame, blur[0], blur[1], radii, angle, color)


def _fmt(v):
    return f"{v:.4f}" if isinstance(v, float) else v


def write_video(
    name: str,
    options: ScenarioOptions,
    path: str | Path,
    config: SyntheticConfig | None = None,
) -> tuple[Path, Path]:
    """Render scenario ``name`` to a video file and a ground-truth CSV (``<stem>_truth.csv``)."""
    config = config if config is not None else SyntheticConfig()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    csv_path = path.with_name(path.stem + "_truth.csv")
    with atomic_path(path) as video_tmp, atomic_path(csv_path) as csv_tmp:
        writer = cv2.VideoWriter(str(video_tmp), cv2.VideoWriter_fourcc(*config.codec),
                                 float(options.camera_fps), config.size)
        if not writer.isOpened():
            raise CpgBlocksError(
                f"cannot write video {str(path)!r} with codec {config.codec!r}: "
                "use codec 'MJPG' with an .avi file"
            )
        writer.set(cv2.VIDEOWRITER_PROP_QUALITY, float(config.quality))
        try:
            with csv_tmp.open("w", newline="", encoding="utf-8") as fh:
                out = csv.DictWriter(fh, fieldnames=TRUTH_COLUMNS)
                out.writeheader()
                for frame, row in render_frames(name, options, config):
                    writer.write(frame)
                    out.writerow({k: _fmt(v) for k, v in row.items()})
        finally:
            writer.release()
    return path, csv_path


def scenario_video(
    name: str,
    options: ScenarioOptions,
    path: str | Path,
    size: tuple[int, int] = (320, 240),
) -> tuple[Path, Path]:
    """Generate the synthetic video of one interaction: returns ``(video_path, truth_csv_path)``.

    ``path`` is the video file (MJPG .avi), or an existing directory, in which case the file is
    ``<name>_<W>x<H>.avi``.
    """
    path = Path(path)
    if path.is_dir():
        path = path / f"{name}_{size[0]}x{size[1]}.avi"
    return write_video(name, options, path, replace(SyntheticConfig(), size=tuple(size)))


def read_truth(csv_path: str | Path) -> dict[str, np.ndarray]:
    """Read a ground-truth CSV written by :func:`write_video` into arrays."""
    with Path(csv_path).open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out: dict[str, np.ndarray] = {}
    for col in TRUTH_COLUMNS:
        vals = [float(r[col]) for r in rows]
        out[col] = np.asarray(vals, dtype=int if col in ("frame", "visible") else float)
    out["visible"] = out["visible"].astype(bool)
    return out
