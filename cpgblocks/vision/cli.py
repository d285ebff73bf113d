"""Track the human hand in a video file or an image folder with the background-subtraction
pipeline of Jouaiti & Hénaff 2019 (section IV.A). Writes one CSV row per frame:
frame,time_s,x,y,px_x,px_y,detected (x right, y up, in [-1, 1]).

``cpgblocks track VIDEO``; the paragraph above is its ``--help`` description.
"""

from __future__ import annotations

import sys
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cpgblocks.core.atomic import atomic_path
from cpgblocks.core.errors import ParameterError, UsageError
from cpgblocks.vision.config import TrackerConfig, load_config
from cpgblocks.vision.track import track_file, write_csv

__all__ = ["register"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "track", description=__doc__.split("\n\n", 1)[0],
        help="track the hand in a video (CSV to stdout or --csv, optional plot)")
    p.add_argument("video", metavar="VIDEO", help="video file (e.g. MJPG .avi) or image folder")
    p.add_argument("--csv", metavar="FILE", help="write the track here (default: stdout)")
    # not --config, the global option before the command (option defaults); the former
    # spelling stays accepted after the command
    p.add_argument("--tracker-config", "--config", dest="tracker_config", metavar="TOML",
                   help="tracker options from a TOML file ([tracker] table or flat); "
                        "--config after the command is its former spelling, still accepted "
                        "(cpgblocks --config FILE before the command reads option defaults)")
    p.add_argument("--plot", metavar="PNG", help="plot x, y and detection over time")
    p.add_argument("--fps", type=float, help="frame rate of an image folder (default 10)")
    p.set_defaults(func=_track)


def _track(args) -> int:
    video = Path(args.video)
    if not video.exists():
        raise UsageError(f"VIDEO {args.video!r} does not exist (expected a video file or folder)")
    if args.fps is not None and not (0 < args.fps <= 1000):
        raise UsageError(f"--fps {args.fps!r} is not allowed: expected a number in (0, 1000]")
    try:
        config = load_config(args.tracker_config) if args.tracker_config else TrackerConfig()
    except ParameterError as exc:
        raise UsageError(f"--tracker-config: {exc}") from None
    out = track_file(video, config, args.fps)
    if args.csv:
        write_csv(out, args.csv)
    else:
        write_csv(out, sys.stdout)
    if args.plot:
        _plot(out, args.plot, str(video))
    median = float(sorted(out.ms_per_frame)[len(out.ms_per_frame) // 2]) if out.frame.size else 0
    counts = ", ".join(f"{k} {v}" for k, v in sorted(out.status_counts().items()))
    print(
        f"tracked {out.frame.size} frames at {out.fps:g} fps: detected "
        f"{100 * out.detection_rate:.1f} %, median {median:.2f} ms/frame ({counts}); "
        f"source: {out.source_status}",
        file=sys.stderr,
    )
    return 0


def _plot(out, path: str, title: str) -> None:
    fig = Figure(figsize=(8, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(out.time_s, out.x, label="x (F_H)")
    ax.plot(out.time_s, out.y, label="y (F_V)")
    missed = ~out.detected
    if missed.any():
        ax.plot(out.time_s[missed], out.x[missed], "k.", ms=3, label="not detected (held)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("normalised position")
    ax.set_ylim(-1.1, 1.1)
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
