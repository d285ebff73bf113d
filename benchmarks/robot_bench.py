"""Robot backends: PyBullet real-time factor, watchdog latency, closed loop servo vs PyBullet.

    .venv/bin/python benchmarks/robot_bench.py [--seconds 60] [--stalls 20] [--closed-loop]
                                               [--json FILE]

* ``realtime``: simulated seconds of arm physics per wall second for :class:`PyBulletArm`
  (3 driven joints, 20 ms command period, 2 ms physics step, safety layer on), the median of 3
  runs of ``--seconds`` simulated seconds of 1 Hz sine commands, on the wall clock and on the
  process CPU clock (the latter is robust to other jobs sharing the cores). Target ≥ 50.
* ``watchdog``: ``--stalls`` controller stalls against the loopback qi ALMotion service
  (tests/robot/robot_loopback.py); latency = time the hold command reaches the service − time
  of the last controller update. Target ≤ 100 ms (max).
* ``closed_loop`` (``--closed-loop``): the Fig. 2 controller on the ``frequency`` interaction
  (30 s), closed through the servo models and through PyBullet; learned frequencies
  ``f = √((1+σs−σf)/(τm·τs))/2π`` at 15 s and 30 s, and their relative differences.
  Target ≤ 3 %.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "robot"))

from cpgblocks.robot.backend import CMD_PORTS  # noqa: E402
from cpgblocks.robot.joints import DRIVEN_JOINTS, REST_POSTURE  # noqa: E402

REST = np.array([REST_POSTURE[n] for n in DRIVEN_JOINTS])


def bench_realtime(seconds: float, repeat: int = 3) -> dict:
    from cpgblocks.robot.pybullet_backend import PyBulletArm

    rates, cpu_rates = [], []
    for _ in range(repeat):
        arm = PyBulletArm()
        with arm:
            st = arm.initial_state({}, 1)
            n = round(seconds / arm.period)
            t0, c0 = time.perf_counter(), time.process_time()
            for k in range(n):
                t = k * arm.period
                c = REST + 0.3 * math.sin(2 * math.pi * t)
                st = arm.update(st, {p: np.array([[c[i]]]) for i, p in enumerate(CMD_PORTS)},
                                t, {})
                arm.output(st, {})
            rates.append(seconds / (time.perf_counter() - t0))
            cpu_rates.append(seconds / (time.process_time() - c0))
    return {"realtime_factor_median": statistics.median(rates), "runs": rates,
            "cpu_realtime_factor_median": statistics.median(cpu_rates), "cpu_runs": cpu_rates,
            "simulated_s": seconds, "target": 50.0}


def bench_watchdog(stalls: int) -> dict:
    from robot_loopback import LoopbackRobot

    from cpgblocks.robot.naoqi_backend import NaoqiArm, NaoqiOptions

    lat = []
    for _ in range(stalls):
        robot = LoopbackRobot()
        unit = NaoqiArm(NaoqiOptions(url=robot.url, hold_time=0.01,
                                     emergency_stop_on_sigint=False))
        try:
            st = unit.initial_state({}, 1)
            for k in range(5):
                st = unit.update(st, {p: np.array([[v]]) for p, v in zip(CMD_PORTS, REST,
                                                                         strict=True)},
                                 0.02 * k, {})
            t_last = time.monotonic()
            time.sleep(0.25)
            holds = [c for c in robot.motion.named("setAngles") if c[2][2] == 0.1]
            lat.append(holds[0][1] - t_last if holds else math.inf)
        finally:
            unit.close()
            robot.close()
    return {"latency_ms_max": 1e3 * max(lat), "latency_ms_median": 1e3 * statistics.median(lat),
            "stalls": stalls, "timeout_ms": 60.0, "target_ms": 100.0}


def bench_closed_loop() -> dict:
    from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
    from cpgblocks.robot.backend import make_backend
    from cpgblocks.scenarios import hand_trajectory

    def fh(t):
        return hand_trajectory("frequency", np.asarray(t))[0]

    def fv(t):
        return hand_trajectory("frequency", np.asarray(t))[1]

    def freq(sigma):
        return math.sqrt(max(sigma, 0.0) / (0.35 * 3.5)) / (2 * math.pi)

    out = {}
    for kind in ("servo", "pybullet"):
        arm = make_backend("pybullet") if kind == "pybullet" else None
        d = pepper_left_arm(arm=arm)
        t0 = time.perf_counter()
        r = d.compile().simulate(30.0, 0.01, inputs={"F_H": fh, "F_V": fv})
        wall = time.perf_counter() - t0
        if arm is not None:
            arm.close()
        i15 = int(np.searchsorted(r.time, 15.0))
        out[kind] = {"wall_s": wall, **{
            j: {"f15_hz": freq(r[f"sigma_s_{j}"][i15]), "f30_hz": freq(r[f"sigma_s_{j}"][-1])}
            for j in DRIVEN_JOINTS}}
    out["rel_diff"] = {
        j: {k: abs(out["pybullet"][j][k] / out["servo"][j][k] - 1) for k in ("f15_hz", "f30_hz")}
        for j in DRIVEN_JOINTS}
    out["max_rel_diff"] = max(v for d in out["rel_diff"].values() for v in d.values())
    out["target"] = 0.03
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--stalls", type=int, default=20)
    ap.add_argument("--closed-loop", action="store_true")
    ap.add_argument("--only-realtime", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    res = {"platform": platform.platform(), "python": platform.python_version(),
           "load_average": os.getloadavg(), "realtime": bench_realtime(args.seconds)}
    if not args.only_realtime:
        res["watchdog"] = bench_watchdog(args.stalls)
    if args.closed_loop:
        res["closed_loop"] = bench_closed_loop()
    text = json.dumps(res, indent=2)
    sys.stdout.write(text + "\n")
    if args.json:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
