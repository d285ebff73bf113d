"""Hand-tracker speed: median ms per frame for each stage and in total.

    .venv/bin/python benchmarks/vision_bench.py [--frames N] [--configs default,mog2,clahe]
                                                [--threads N] [--json FILE] [--accuracy 30]

Frames are rendered in memory (the synthetic ``infinity`` interaction with noise, flicker and
the white robot hand), so decoding is excluded; MJPG decoding is timed separately. Each stage
is reported as the median over frames of the per-frame minimum over ``--repeat`` runs. Targets with
the default configuration: <= 2 ms at 320x240 and <= 6 ms at 640x480 (the paper: ~20 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from cpgblocks.scenarios import SCENARIOS, ScenarioOptions
from cpgblocks.vision.config import TrackerConfig
from cpgblocks.vision.synthetic import (
    SIZES,
    SyntheticConfig,
    read_truth,
    render_frames,
    write_video,
)
from cpgblocks.vision.track import track_file
from cpgblocks.vision.tracker import STAGES, HandTracker

CONFIGS = {
    "default": TrackerConfig(),
    "mog2": TrackerConfig(background="mog2"),
    "clahe": TrackerConfig(clahe=True, threshold=40),
}
TARGET_MS = {(320, 240): 2.0, (640, 480): 6.0}


def bench(size, config, n_frames, repeat):
    """Per stage: median over frames of the per-frame minimum over ``repeat`` runs.

    The minimum over repeats removes pre-emption by other processes (a shared machine); the
    plain median of the first run is returned as ``total_run1``.
    """
    opts = ScenarioOptions(duration=n_frames / 10.0, t_change=n_frames / 20.0)
    frames = [f for f, _ in render_frames("infinity", opts, SyntheticConfig(size=size))]
    runs = []
    for _ in range(repeat):
        tracker = HandTracker(config, profile=True)
        tracker.learn_background(frames[:: max(1, len(frames) // 10)])
        for f in frames[:10]:  # warm-up (and MOG2 learning)
            tracker.process(f)
        for v in tracker.timings.values():
            v.clear()
        for f in frames:
            tracker.process(f)
        runs.append(tracker.timings)
    ms = {}
    for key in runs[0]:
        per_frame = [min(vals) for vals in zip(*(r[key] for r in runs), strict=False)]
        if per_frame:
            ms[key] = 1e3 * statistics.median(per_frame)
    ms["total_run1"] = 1e3 * statistics.median(runs[0]["total"])
    ok, encoded = cv2.imencode(".jpg", frames[0], [cv2.IMWRITE_JPEG_QUALITY, 95])
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(10):
            cv2.imdecode(encoded, cv2.IMREAD_COLOR)
        best = min(best, (time.perf_counter() - t0) / 10)
    ms["mjpg_decode"] = 1e3 * best
    return ms


def accuracy(duration: float, workdir: Path) -> list[dict]:
    """The synthetic suite (4 interactions x 2 sizes, MJPG videos with a 1 s gap at 60 %):
    RMS error on detected frames, detection rate on frames with the hand visible."""
    rows = []
    opts = ScenarioOptions(duration=duration, t_change=duration / 2)
    for size in SIZES:
        for name in SCENARIOS:
            gap = ((0.6 * duration, 0.6 * duration + 1.0),)  # 1 s without the hand
            syn = SyntheticConfig(size=size, hidden_intervals=gap)
            video, truth_csv = write_video(name, opts, workdir / f"{name}_{size[0]}.avi", syn)
            truth = read_truth(truth_csv)
            out = track_file(video)
            vis = truth["visible"]
            ok = out.detected & vis
            err = np.hypot(out.px_x[ok] - truth["px_x"][ok], out.px_y[ok] - truth["px_y"][ok])
            rows.append(
                {
                    "scenario": name,
                    "size": f"{size[0]}x{size[1]}",
                    "frames": int(vis.size),
                    "hidden": int(np.sum(~vis)),
                    "detection_rate": float(np.mean(out.detected[vis])),
                    "false_detections": int(np.sum(out.detected[~vis])),
                    "rms_px": float(np.sqrt(np.mean(err**2))),
                    "max_px": float(err.max()),
                }
            )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--frames", type=int, default=300, help="frames per run (300 = 30 s)")
    ap.add_argument("--configs", default="default", help="comma list of " + ",".join(CONFIGS))
    ap.add_argument("--repeat", type=int, default=5, help="runs; per-frame minimum is kept")
    ap.add_argument("--threads", type=int, default=None, help="cv2.setNumThreads (default: cv2's)")
    ap.add_argument("--json", help="also write the numbers here")
    ap.add_argument(
        "--accuracy",
        type=float,
        metavar="SECONDS",
        default=None,
        help="also run the accuracy suite with clips of this length (30 = the paper's)",
    )
    args = ap.parse_args(argv)
    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    names = [c.strip() for c in args.configs.split(",") if c.strip()]
    for name in names:
        if name not in CONFIGS:
            ap.error(f"--configs: unknown {name!r}; allowed: {', '.join(CONFIGS)}")
    print(
        f"# vision_bench: OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads, "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}"
    )
    cols = [*STAGES, "total", "total_run1", "mjpg_decode"]
    print(f"{'config':8s} {'size':>8s} " + " ".join(f"{c:>10s}" for c in cols) + "  target")
    results = []
    failed = False
    for name in names:
        for size in SIZES:
            ms = bench(size, CONFIGS[name], args.frames, max(1, args.repeat))
            target = TARGET_MS[size] if name == "default" else None
            verdict = ""
            if target is not None:
                ok = ms["total"] <= target
                failed |= not ok
                verdict = f"<= {target:g} ms {'OK' if ok else 'FAIL'}"
            print(
                f"{name:8s} {size[0]:>4d}x{size[1]:<3d} "
                + " ".join(f"{ms.get(c, 0.0):10.3f}" for c in cols)
                + f"  {verdict}"
            )
            results.append({"config": name, "size": list(size), "median_ms": ms})
    print(
        "# median over frames of the per-frame min over repeats, ms; 'total' is the whole "
        "HandTracker.process call, 'total_run1' the plain median of one run (includes "
        "pre-emption on a loaded machine); mjpg_decode (not part of the tracker) for scale"
    )
    print(f"# load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    if args.accuracy:
        with tempfile.TemporaryDirectory() as tmp:
            acc = accuracy(args.accuracy, Path(tmp))
        print(f"# accuracy on the synthetic suite, {args.accuracy:g} s clips (MJPG q95)")
        print(
            f"{'scenario':10s} {'size':>8s} {'frames':>6s} {'hidden':>6s} {'detect%':>8s} "
            f"{'false':>5s} {'rms_px':>7s} {'max_px':>7s}"
        )
        for r in acc:
            limit = 2.0 if r["size"] == "320x240" else 3.0
            good = r["rms_px"] <= limit and r["detection_rate"] >= 0.98
            failed |= not good
            print(
                f"{r['scenario']:10s} {r['size']:>8s} {r['frames']:6d} {r['hidden']:6d} "
                f"{100 * r['detection_rate']:8.2f} {r['false_detections']:5d} "
                f"{r['rms_px']:7.3f} {r['max_px']:7.3f}  {'OK' if good else 'FAIL'}"
            )
        results.append({"accuracy": acc})
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
