"""Frame sources: video file, image folder, camera index, Pepper's ALVideoDevice over qi."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cpgblocks.scenarios import ScenarioOptions
from cpgblocks.vision.sources import (
    CameraSource,
    FrameSourceError,
    ImageFolderSource,
    NaoqiCameraSource,
    VideoFileSource,
    open_source,
)
from cpgblocks.vision.synthetic import SyntheticConfig, read_truth, write_video
from cpgblocks.vision.track import track_file
from cpgblocks.vision.tracker import HandTracker, Status

OPTS = ScenarioOptions(duration=4.0, t_change=2.0)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("src") / "clip.avi"
    return write_video("infinity", OPTS, path, SyntheticConfig(hidden_intervals=()))


def read_all(src):
    return [f for f in src]


def test_video_file_source(clip):
    video, _ = clip
    with VideoFileSource(video) as src:
        frames = read_all(src)
        assert src.status == "ok" and src.fps == 10.0
    assert len(frames) == 40
    assert frames[3].index == 3 and frames[3].time_s == pytest.approx(0.3)
    assert frames[0].image.shape == (240, 320, 3) and frames[0].image.dtype == np.uint8


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(FrameSourceError, match="does not exist"):
        VideoFileSource(tmp_path / "nope.avi")
    garbage = tmp_path / "garbage.avi"
    # random bytes may pass OpenCV's probe (ffmpeg reads some as a VVC stream): then the refusal
    # comes at the first frame, as the class promises
    for seed in range(8):
        garbage.write_bytes(np.random.default_rng(seed).bytes(40000))
        with pytest.raises(FrameSourceError, match="corrupt"):
            list(VideoFileSource(garbage))
    empty = tmp_path / "empty.avi"
    empty.write_bytes(b"")
    with pytest.raises(FrameSourceError, match="corrupt"):
        VideoFileSource(empty)


def test_truncated_file_reports_status(clip, tmp_path):
    video, _ = clip
    data = video.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    log = track_file(cut)  # no exception: a clear status instead
    assert 5 < log.frame.size < 40
    assert log.source_status == "truncated"
    # a file cut inside its header cannot be opened at all
    head = tmp_path / "head.avi"
    head.write_bytes(data[:2000])
    with pytest.raises(FrameSourceError):
        track_file(head)


def test_corrupt_frames_midway(clip, tmp_path):
    video, _ = clip
    data = bytearray(video.read_bytes())
    start = len(data) // 3
    for i in range(start, start + 5000):
        data[i] = (data[i] * 7 + 3) & 0xFF
    bad = tmp_path / "bad.avi"
    bad.write_bytes(bytes(data))
    log = track_file(bad)  # decoding errors end or damage frames, never raise
    assert log.frame.size >= 10
    assert log.source_status in ("ok", "truncated")


def test_image_folder_with_undecodable_image(clip, tmp_path):
    video, truth_csv = clip
    folder = tmp_path / "frames"
    folder.mkdir()
    with VideoFileSource(video) as src:
        for f in src:
            cv2.imwrite(str(folder / f"f{f.index:04d}.png"), f.image)
    (folder / "f0005.png").write_bytes(b"not a png")
    (folder / "notes.txt").write_text("ignored")
    with ImageFolderSource(folder, fps=10) as src:
        frames = read_all(src)
        assert src.status.startswith("error: 1 undecodable")
    assert len(frames) == 40 and frames[5].image is None
    log = track_file(folder)
    assert log.status[5] == "bad_frame" and not log.detected[5]
    truth = read_truth(truth_csv)
    ok = log.detected
    assert ok.sum() == 39
    err = np.hypot(log.px_x[ok] - truth["px_x"][ok], log.px_y[ok] - truth["px_y"][ok])
    assert np.sqrt(np.mean(err**2)) < 2.0
    with pytest.raises(FrameSourceError, match="holds no image"):
        ImageFolderSource(tmp_path / "frames" / ".." / "frames" / "..")
    assert isinstance(open_source(folder), ImageFolderSource)


def test_camera_that_cannot_be_opened():
    with pytest.raises(FrameSourceError, match="camera index 63 cannot be opened"):
        CameraSource(63)
    with pytest.raises(FrameSourceError, match="camera index 62"):
        open_source(62)


def test_wrong_frame_size_midway_in_stream(clip):
    video, _ = clip
    tr = HandTracker()
    with VideoFileSource(video) as src:
        frames = [f.image for f in src]
    tr.learn_background(frames[::4])
    out = [tr.process(f) for f in frames[:5]]
    out.append(tr.process(cv2.resize(frames[5], (640, 480))))
    out += [tr.process(f) for f in frames[6:10]]
    assert out[5].status == Status.WRONG_SIZE and not out[5].detected
    assert out[5].x == out[4].x
    assert all(r.status == Status.OK for r in out[6:])


# --------------------------------------------------------------------------- NAOqi


@pytest.fixture(scope="module")
def robot(clip):
    qi = pytest.importorskip("qi")
    del qi
    from cpgblocks.vision.naoqi_sim import serve_video_device

    with serve_video_device(clip[0]) as url:
        yield url


def test_naoqi_camera_serves_video_frames(robot, clip):
    video, truth_csv = clip
    with VideoFileSource(video) as src:
        expected = [f.image for f in src]
    with NaoqiCameraSource(robot, pace=False, max_frames=45) as cam:
        got = read_all(cam)
        assert cam.status == "ok"
    assert len(got) == 45
    assert np.array_equal(got[0].image, expected[0])
    assert np.array_equal(got[39].image, expected[39])
    assert np.array_equal(got[41].image, expected[1])  # the service loops
    assert got[10].time_s == pytest.approx(1.0)
    # tracking through the robot path gives the same answer as from the file
    tr = HandTracker()
    tr.learn_background(expected[::4])
    res = [tr.process(f.image) for f in got[:40]]
    truth = read_truth(truth_csv)
    err = np.hypot(
        np.array([r.px_x for r in res]) - truth["px_x"],
        np.array([r.px_y for r in res]) - truth["px_y"],
    )
    assert all(r.detected for r in res) and np.sqrt(np.mean(err**2)) < 2.0


@pytest.mark.parametrize(("space", "shape"), [(11, (480, 640, 3)), (0, (480, 640))])
def test_naoqi_colour_spaces_and_resolution(robot, clip, space, shape):
    with VideoFileSource(clip[0]) as src:
        first = next(iter(src)).image
    with NaoqiCameraSource(robot, resolution=2, color_space=space, pace=False) as cam:
        stamp, image = cam.read()
    assert image.shape == shape and np.isfinite(stamp)
    big = cv2.resize(first, (640, 480), interpolation=cv2.INTER_AREA)
    if space == 11:  # kRGB is converted back to BGR
        assert np.array_equal(image, big)
    else:
        assert np.abs(image.astype(int) - cv2.cvtColor(big, cv2.COLOR_BGR2GRAY)).max() <= 1


def test_naoqi_paced_at_fps(robot):
    import time

    t0 = time.monotonic()
    with NaoqiCameraSource(robot, fps=20, max_frames=5) as cam:
        n = len(read_all(cam))
    assert n == 5 and time.monotonic() - t0 >= 0.19


def test_naoqi_errors(robot):
    with pytest.raises(Exception, match="resolution"):
        NaoqiCameraSource(robot, resolution=7)
    with pytest.raises(Exception, match="color_space"):
        NaoqiCameraSource(robot, color_space=9)
    with pytest.raises(FrameSourceError, match="cannot connect"):
        NaoqiCameraSource("tcp://127.0.0.1:1")
    cam = NaoqiCameraSource(robot, pace=False)
    cam._video.unsubscribe(cam._handle)  # the robot dropped our subscription
    frames = read_all(cam)
    assert frames == [] and cam.status.startswith("error: ALVideoDevice.getImageRemote failed")
    cam.close()
