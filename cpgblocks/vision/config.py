"""Options of the hand-tracking pipeline (Jouaiti & Hénaff 2019, section IV.A), every step
switchable, with validation and TOML loading."""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from cpgblocks.core.errors import ParameterError

__all__ = ["BACKGROUNDS", "POLARITIES", "TrackerConfig", "load_config"]

BACKGROUNDS = ("reference", "mog2", "none")
POLARITIES = ("brighter", "absdiff")


@dataclass(frozen=True)
class _Range:
    """Allowed values of a numeric option, closed ``[lo, hi]`` unless marked."""

    lo: float
    hi: float
    odd: bool = False  # integer sizes: odd only (0 = off where lo is 0)
    lo_open: bool = False  # real options: lo itself excluded


def _ranged(default, lo, hi, *, odd=False, lo_open=False):
    """A numeric option and its allowed range, checked as the field's declared type (int or
    float) says."""
    return field(default=default, metadata={"range": _Range(lo, hi, odd, lo_open)})


@dataclass(frozen=True)
class TrackerConfig:
    """Pipeline options; sizes are in pixels of the processed frame, levels in 0..255 grey.

    Steps in order: grey conversion, CLAHE, Gaussian blur, background subtraction + threshold,
    removal of white parts, morphological opening then closing, largest blob and its centroid.
    """

    # CLAHE contrast enhancement ("if needed", off by default)
    clahe: bool = False
    clahe_clip: float = _ranged(2.0, 0.0, 100.0, lo_open=True)
    clahe_tile: int = _ranged(8, 1, 64)
    # removal of white parts (the robot's own hand): bright and colourless pixels,
    # luma Y >= white_threshold and |Cr - 128|, |Cb - 128| <= white_chroma (YCrCb)
    remove_white: bool = True
    white_threshold: int = _ranged(150, 1, 255)
    white_chroma: int = _ranged(16, 0, 127)
    # for grey frames (no colour to tell white from skin)
    white_threshold_grey: int = _ranged(220, 1, 255)
    # odd kernel size growing the white mask over its blurred rim; 0 = off
    white_dilate: int = _ranged(5, 0, 51, odd=True)
    # Gaussian blur
    blur: bool = True
    blur_ksize: int = _ranged(5, 1, 51, odd=True)
    # background model
    background: str = "reference"  # "reference" (learned from the first frames), "mog2", "none"
    reference_frames: int = _ranged(10, 1, 1000)  # frames whose per-pixel median is the reference
    # running update of background pixels per frame; 0 = frozen
    reference_update: float = _ranged(0.05, 0.0, 1.0)
    polarity: str = "brighter"  # hand brighter than the background (black backdrop), or absdiff
    # grey-level difference (or absolute level for background="none")
    threshold: int = _ranged(25, 1, 254)
    mog2_history: int = _ranged(100, 1, 100000)
    # squared Mahalanobis distance; 16 picks up the sleeves
    mog2_var_threshold: float = _ranged(100.0, 0.0, 1e4, lo_open=True)
    # frames in a row with too much foreground before relearning
    relearn_after: int = _ranged(10, 1, 100000)
    # morphology
    morphology: bool = True
    open_ksize: int = _ranged(3, 0, 51, odd=True)
    close_ksize: int = _ranged(7, 0, 51, odd=True)
    # blobs
    min_area_frac: float = _ranged(0.002, 0.0, 1.0)  # smallest hand blob, fraction of the frame
    # more foreground than this: lighting change, not a hand
    max_area_frac: float = _ranged(0.25, 0.0, 1.0, lo_open=True)
    # a second blob this large (vs the largest) flags two_blobs
    second_blob_ratio: float = _ranged(0.3, 0.0, 1.0, lo_open=True)
    reject_two_blobs: bool = False  # if True, two comparable blobs count as no detection
    # frame checks
    black_level: float = _ranged(5.0, 0.0, 255.0)  # mean grey below this: black frame
    saturated_level: float = _ranged(245.0, 0.0, 255.0)  # mean grey above this: saturated frame
    # output
    edge_margin: float = _ranged(0.2, 0.0, 0.9)  # see cpgblocks.vision.geometry

    def __post_init__(self) -> None:
        _choice("background", self.background, BACKGROUNDS)
        _choice("polarity", self.polarity, POLARITIES)
        for name in ("clahe", "remove_white", "blur", "morphology", "reject_two_blobs"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(
                    f"TrackerConfig.{name}={getattr(self, name)!r} is not allowed: "
                    "expected true or false"
                )
        for f in fields(self):
            r = f.metadata.get("range")
            if r is None:
                continue
            if f.type in ("int", int):
                _int(f.name, getattr(self, f.name), r.lo, r.hi, odd=r.odd)
            else:
                _num(f.name, getattr(self, f.name), r.lo, r.hi, lo_open=r.lo_open)
        if self.min_area_frac >= self.max_area_frac:
            raise ParameterError(
                f"TrackerConfig.min_area_frac={self.min_area_frac!r} is not allowed: must be "
                f"below max_area_frac={self.max_area_frac!r}"
            )
        if self.black_level >= self.saturated_level:
            raise ParameterError(
                f"TrackerConfig.black_level={self.black_level!r} is not allowed: must be below "
                f"saturated_level={self.saturated_level!r}"
            )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrackerConfig:
        """Build from a mapping; unknown keys raise ParameterError listing the allowed ones."""
        if not isinstance(data, dict):
            raise ParameterError(f"tracker config {data!r} is not allowed: expected a table")
        allowed = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            raise ParameterError(
                f"tracker config: unknown option(s) {', '.join(unknown)}; "
                f"allowed: {', '.join(allowed)}"
            )
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def load_config(path: str | Path) -> TrackerConfig:
    """Read a TOML file: either flat keys or a ``[tracker]`` table of :class:`TrackerConfig`."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"tracker config file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ParameterError(
            f"tracker config file {str(path)!r} is not valid TOML: {exc}"
        ) from None
    if "tracker" in data:
        data = data["tracker"]
    return TrackerConfig.from_dict(data)


def _choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ParameterError(
            f"TrackerConfig.{name}={value!r} is not allowed: expected one of {', '.join(allowed)}"
        )


def _int(name: str, value: object, lo: int, hi: int, *, odd: bool = False) -> None:
    ok = isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi
    if ok and odd:
        ok = value % 2 == 1 or value == 0
    if not ok:
        extra = " and odd (or 0 = off)" if odd and lo == 0 else (" and odd" if odd else "")
        raise ParameterError(
            f"TrackerConfig.{name}={value!r} is not allowed: expected an integer in "
            f"[{lo}, {hi}]{extra}"
        )


def _num(name: str, value: object, lo: float, hi: float, *, lo_open: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if ok:
        v = float(value)
        ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise ParameterError(
            f"TrackerConfig.{name}={value!r} is not allowed: expected a number in "
            f"{left}{lo:g}, {hi:g}]"
        )
