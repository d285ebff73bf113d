"""HandTracker pipeline: statuses for every bad case, options, configuration."""

from __future__ import annotations

import numpy as np
import pytest

from cpgblocks.core.errors import ParameterError
from cpgblocks.scenarios import ScenarioOptions
from cpgblocks.vision.config import TrackerConfig, load_config
from cpgblocks.vision.geometry import to_normalised, to_pixels
from cpgblocks.vision.synthetic import SyntheticConfig, render_frames
from cpgblocks.vision.tracker import STAGES, HandTracker, Status

W, H = 320, 240
BG = 20


def blank(level=BG, size=(W, H)):
    rng = np.random.default_rng(0)
    img = np.full((size[1], size[0], 3), level, np.int16)
    img += rng.integers(-3, 4, img.shape, dtype=np.int16)
    return np.clip(img, 0, 255).astype(np.uint8)


def with_hand(center, radius=15, img=None, color=(95, 135, 205)):
    import cv2

    img = blank() if img is None else img.copy()
    cv2.circle(img, (int(center[0]), int(center[1])), radius, color, -1)
    return img


def primed(config=None):
    tr = HandTracker(config or TrackerConfig())
    tr.learn_background([blank()])
    return tr


def test_single_hand_position_and_convention():
    tr = primed()
    res = tr.process(with_hand((250, 60)))
    assert res.status == Status.OK and res.detected and res.confidence == 1.0
    assert res.px_x == pytest.approx(250, abs=0.5) and res.px_y == pytest.approx(60, abs=0.5)
    assert res.x > 0 and res.y > 0  # right and up
    x, y = to_normalised(250, 60, (W, H), 0.2)
    assert (res.x, res.y) == pytest.approx((float(x), float(y)))
    px, py = to_pixels(x, y, (W, H), 0.2)
    assert (float(px), float(py)) == pytest.approx((250, 60))
    assert to_normalised(0, 0, (W, H))[0] == -1.0  # clipped in the margin


def test_no_hand_holds_last_value():
    tr = primed()
    first = tr.process(with_hand((100, 100)))
    res = tr.process(blank())
    assert res.status == Status.NO_HAND and not res.detected and res.confidence == 0.0
    assert (res.x, res.y, res.px_x, res.px_y) == (first.x, first.y, first.px_x, first.px_y)


def test_before_any_detection_holds_centre():
    tr = primed()
    res = tr.process(blank())
    assert res.status == Status.NO_HAND
    assert (res.x, res.y) == (0.0, 0.0)
    assert (res.px_x, res.px_y) == ((W - 1) / 2, (H - 1) / 2)


def test_two_blobs_flagged_and_optionally_rejected():
    img = with_hand((80, 120), img=with_hand((240, 120), radius=13))
    res = primed().process(img)
    assert res.status == Status.TWO_BLOBS and res.detected and res.n_blobs == 2
    assert res.px_x == pytest.approx(80, abs=0.5)  # the largest blob
    assert 0.5 < res.confidence < 0.7
    rej = primed(TrackerConfig(reject_two_blobs=True)).process(img)
    assert rej.status == Status.TWO_BLOBS and not rej.detected
    # a small speck is neither a hand nor a second blob
    speck = with_hand((80, 120), img=with_hand((240, 120), radius=2))
    res = primed().process(speck)
    assert res.status == Status.OK and res.n_blobs == 1


def test_white_robot_hand_is_removed():
    robot = with_hand((200, 180), radius=15, color=(235, 235, 235))
    assert primed().process(robot).status == Status.NO_HAND
    both = with_hand((100, 80), img=robot)
    res = primed().process(both)
    assert res.status == Status.OK and res.px_x == pytest.approx(100, abs=0.5)
    # white is "bright and colourless": a dimly lit robot hand is still white, bright skin is not
    dim = with_hand((200, 180), radius=15, color=(165, 165, 165))
    assert primed().process(dim).status == Status.NO_HAND
    bright_skin = with_hand((100, 80), color=(150, 190, 250))
    assert primed().process(bright_skin).status == Status.OK
    # without white removal the robot hand is the larger blob
    res = primed(TrackerConfig(remove_white=False)).process(
        with_hand((100, 80), radius=10, img=robot)
    )
    assert res.px_x == pytest.approx(200, abs=1)


@pytest.mark.parametrize(
    ("frame", "status"),
    [
        (np.zeros((H, W, 3), np.uint8), Status.BLACK),
        (np.full((H, W, 3), 255, np.uint8), Status.SATURATED),
        (None, Status.BAD_FRAME),
        (np.zeros((H, W, 3), np.float32), Status.BAD_FRAME),
        (np.zeros((H, W, 2), np.uint8), Status.BAD_FRAME),
        (np.zeros((0,), np.uint8), Status.BAD_FRAME),
        ("not an image", Status.BAD_FRAME),
        (blank(size=(640, 480)), Status.WRONG_SIZE),
    ],
    ids=["black", "saturated", "none", "float", "2ch", "empty", "str", "wrong_size"],
)
def test_bad_frames_give_status_and_hold(frame, status):
    tr = primed()
    good = tr.process(with_hand((120, 90)))
    res = tr.process(frame)
    assert res.status == status and not res.detected
    assert (res.x, res.y) == (good.x, good.y)
    # and the tracker carries on with good frames
    again = tr.process(with_hand((140, 90)))
    assert again.status == Status.OK and again.px_x == pytest.approx(140, abs=0.5)


def test_grey_and_bgra_frames():
    import cv2

    tr = primed()
    img = with_hand((120, 90))
    assert tr.process(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)).status == Status.OK
    assert tr.process(cv2.cvtColor(img, cv2.COLOR_BGR2BGRA)).status == Status.OK
    assert tr.process(img[:, :, :1]).status == Status.OK


def test_streaming_learns_reference_then_tracks():
    syn = SyntheticConfig(hidden_intervals=())
    pairs = list(render_frames("amplitude", ScenarioOptions(duration=4), syn))
    frames, truth = [f for f, _ in pairs], [r for _, r in pairs]
    tr = HandTracker(TrackerConfig(reference_frames=10))
    out = [tr.process(f) for f in frames]
    assert [r.status for r in out[:10]] == [Status.LEARNING] * 10
    assert tr.background_ready
    # the hand was in view while learning: ghosts heal within 1 s
    later = out[20:]
    assert all(r.detected for r in later)
    err = [
        np.hypot(r.px_x - t["px_x"], r.px_y - t["px_y"])
        for r, t in zip(later, truth[20:], strict=True)
    ]
    assert np.sqrt(np.mean(np.square(err))) < 2.0


@pytest.mark.parametrize(
    "config",
    [
        TrackerConfig(background="mog2"),
        TrackerConfig(background="none", threshold=60),
        TrackerConfig(clahe=True, threshold=40),
        TrackerConfig(polarity="absdiff"),
        TrackerConfig(blur=False, morphology=False),
        TrackerConfig(open_ksize=0, close_ksize=0, white_dilate=0, reference_update=0.0),
    ],
    ids=["mog2", "none", "clahe", "absdiff", "no_blur_morph", "no_kernels"],
)
def test_alternative_pipelines_track(config):
    opts = ScenarioOptions(duration=5, t_change=2.5)
    syn = SyntheticConfig(hidden_intervals=())
    pairs = list(render_frames("infinity", opts, syn))
    tr = HandTracker(config)
    if config.background == "reference":
        tr.learn_background([f for f, _ in pairs[::5]])
    res = [tr.process(f) for f, _ in pairs]
    tail = range(15, len(pairs))  # MOG2 needs a few frames
    det = np.array([res[i].detected for i in tail])
    assert det.mean() >= 0.95
    err = [
        np.hypot(res[i].px_x - pairs[i][1]["px_x"], res[i].px_y - pairs[i][1]["px_y"])
        for i in tail
        if res[i].detected
    ]
    assert np.sqrt(np.mean(np.square(err))) < 3.0


def test_lighting_jump_relearns():
    tr = primed(TrackerConfig(relearn_after=3, reference_frames=2))
    bright = blank(level=120)
    statuses = [tr.process(bright).status for _ in range(6)]
    assert statuses[:3] == [Status.TOO_LARGE] * 3
    assert statuses[3:5] == [Status.LEARNING] * 2
    assert statuses[5] == Status.NO_HAND
    res = tr.process(with_hand((100, 100), img=bright, color=(60, 150, 255)))
    assert res.detected and res.px_x == pytest.approx(100, abs=0.5)


def test_profile_and_mask():
    tr = HandTracker(profile=True, keep_mask=True)
    tr.learn_background([blank()])
    for _ in range(3):
        tr.process(with_hand((100, 100)))
    assert set(tr.timings) == {*STAGES, "total"}
    assert all(len(v) == 3 for v in tr.timings.values())
    assert tr.last_mask is not None and tr.last_mask.shape == (H, W)
    assert tr.last_mask[100, 100] == 255 and tr.last_mask[10, 10] == 0
    tr.reset()
    assert tr.frame_size is None and not tr.background_ready


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"background": "knn"}, "background"),
        ({"polarity": "darker"}, "polarity"),
        ({"blur_ksize": 4}, "blur_ksize"),
        ({"open_ksize": 2}, "open_ksize"),
        ({"threshold": 0}, "threshold"),
        ({"clahe": "yes"}, "clahe"),
        ({"reference_update": 1.5}, "reference_update"),
        ({"min_area_frac": 0.5, "max_area_frac": 0.4}, "min_area_frac"),
        ({"edge_margin": float("nan")}, "edge_margin"),
    ],
)
def test_config_validation(kwargs, word):
    with pytest.raises(ParameterError, match=word):
        TrackerConfig(**kwargs)
    with pytest.raises(ParameterError, match="config"):
        HandTracker(config={"threshold": 3})


def test_load_config(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text('[tracker]\nbackground = "mog2"\nclahe = true\nthreshold = 30\n')
    cfg = load_config(p)
    assert (cfg.background, cfg.clahe, cfg.threshold) == ("mog2", True, 30)
    p.write_text("threshold = 40\n")
    assert load_config(p).threshold == 40
    p.write_text("treshold = 40\n")
    with pytest.raises(ParameterError, match="treshold.*allowed: clahe"):
        load_config(p)
    p.write_text("threshold = = 4\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_config(p)
    with pytest.raises(ParameterError, match="does not exist"):
        load_config(tmp_path / "missing.toml")
    assert TrackerConfig.from_dict(TrackerConfig().to_dict()) == TrackerConfig()


def test_synthetic_config_and_writer_errors(tmp_path):
    from cpgblocks.core.errors import CpgBlocksError
    from cpgblocks.vision.synthetic import write_video

    for kwargs, word in (
        ({"size": (10, 10)}, "size"),
        ({"noise_std": -1.0}, "noise_std"),
        ({"flicker": 0.9}, "flicker"),
        ({"exposure_s": 1.0}, "exposure_s"),
        ({"robot_delay_s": -1.0}, "robot_delay_s"),
        ({"codec": "MJPEG"}, "codec"),
    ):
        with pytest.raises(ParameterError, match=word):
            SyntheticConfig(**kwargs)
    with pytest.raises(CpgBlocksError, match="cannot write video"):
        write_video(
            "frequency",
            ScenarioOptions(duration=1),
            tmp_path / "x.zzz",
            SyntheticConfig(codec="ZZZZ"),
        )


def test_geometry_round_trip():
    rng = np.random.default_rng(0)
    for size in ((320, 240), (640, 480)):
        x, y = rng.uniform(-1, 1, 100), rng.uniform(-1, 1, 100)
        px, py = to_pixels(x, y, size)
        assert np.all((px > 0) & (px < size[0] - 1) & (py > 0) & (py < size[1] - 1))
        bx, by = to_normalised(px, py, size)
        np.testing.assert_allclose(bx, x, atol=1e-12)
        np.testing.assert_allclose(by, y, atol=1e-12)
