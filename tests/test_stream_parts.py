"""The pieces of StreamEngine's state (issue 12): the saliency map's reuse, the face
detector's schedule and the camera's motion estimator."""

import cv2
import numpy as np

import engine.stream as stream
from engine.motion import MotionEstimator
from engine.stream import FaceSchedule, SaliencyReuse, StreamConfig, StreamEngine


def _picture(seed=0, shape=(120, 160)):
    rng = np.random.RandomState(seed)
    g = cv2.GaussianBlur(rng.rand(*shape).astype(np.float32) * 255, (0, 0), 2)
    return cv2.cvtColor(np.clip(g, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)


def test_saliency_reused_while_young_and_still_then_recomputed():
    calls = []

    def backend(work):
        calls.append(work.shape)
        return np.full(work.shape[:2], 0.5, np.float32)

    reuse = SaliencyReuse(StreamConfig(saliency_reuse=6.0, saliency_every=2))
    work = _picture()
    stats = {}
    first = reuse.for_detection(backend, work, 1.0, np.zeros(2), np.inf, stats)
    assert stats["saliency"] == "computed" and len(calls) == 1 and first.shape == work.shape[:2]
    reuse.for_detection(backend, work, 1.0, np.array([2.0, 0.0]), 1.0, stats)
    assert stats["saliency"] == "reused" and len(calls) == 1 and reuse.age == 1
    reuse.for_detection(backend, work, 1.0, np.zeros(2), 1.0, stats)  # too old now
    assert stats["saliency"] == "computed" and len(calls) == 2 and reuse.age == 0
    reuse.for_detection(backend, work, 1.0, np.zeros(2), 10.0, stats)  # the picture changed
    assert len(calls) == 3
    assert reuse.for_detection(None, work, 1.0, np.zeros(2), 0.0, stats) is None


def test_saliency_carried_lazily_and_moved_when_used():
    reuse = SaliencyReuse(StreamConfig())
    reuse.carry(np.array([3.0, 0.0]))  # nothing kept: nothing ages
    assert reuse.age == 0 and not reuse.pending.any() and reuse.now() is None
    sal = np.zeros((40, 60), np.float32)
    sal[10:20, 10:20] = 1.0
    reuse.map, reuse.scale = sal, 0.5
    reuse.carry(np.array([8.0, 4.0]))
    assert reuse.age == 1 and np.array_equal(reuse.pending, [4.0, 2.0])
    moved = reuse.now()
    assert np.array_equal(moved, SaliencyReuse.moved(sal, np.array([4.0, 2.0])))
    assert moved[15, 17] == 1.0 and not reuse.pending.any()
    reuse.clear()
    assert reuse.map is None and reuse.scale == 1.0


def test_saliency_kept_from_the_detector_without_a_backend():
    reuse = SaliencyReuse(StreamConfig())
    det = np.ones((12, 16), np.float32)
    reuse.detected(None, None, det, (12, 16))
    assert reuse.map is det
    reuse.detected(None, None, det, (24, 32))  # another size: not the working map
    assert reuse.map is det
    reuse.detected(lambda w: w, None, det, (12, 16))  # a backend that gave nothing: forgotten
    assert reuse.map is None


def test_faces_run_every_n_frames_and_move_with_the_camera(monkeypatch):
    runs = []

    def fake(gray, min_side):
        runs.append(gray.shape)
        return np.array([[10.0, 10.0, 30.0, 30.0]])

    monkeypatch.setattr(stream, "detect_faces", fake)  # looked up through engine.stream
    det = StreamEngine().detector
    faces = FaceSchedule(StreamConfig(face_every=2), own=True)
    img = _picture()
    stats = {}
    assert faces.now(img, det, stats).tolist() == [[10.0, 10.0, 30.0, 30.0]] and stats["faces"] == "computed"
    faces.move(np.array([1.0, 2.0]))
    assert faces.now(img, det, stats).tolist() == [[11.0, 12.0, 31.0, 32.0]] and stats["faces"] == "reused"
    faces.move(np.zeros(2))
    faces.now(img, det, stats)
    assert stats["faces"] == "computed" and len(runs) == 2
    assert len(FaceSchedule(StreamConfig(face_every=0), own=True).now(img, det, {})) == 0
    assert len(FaceSchedule(StreamConfig(), own=False).now(img, det, {})) == 0
    assert len(runs) == 2


def test_motion_estimator_measures_a_pan_in_frame_pixels():
    big = _picture(1, (480, 640))
    shifted = cv2.warpAffine(big, np.float32([[1, 0, 8], [0, 1, 0]]), (640, 480), borderMode=cv2.BORDER_REFLECT)
    cam = MotionEstimator(160)
    grey, hist, s = cam.thumbnail(big)
    assert grey.shape == (120, 160) and grey.dtype == np.float32 and s == 0.25
    assert abs(float(hist.sum()) - 1.0) < 1e-5
    cam.keep((640, 480), grey, hist)
    g2, _, s2 = cam.thumbnail(shifted)
    motion, change = cam.measure(g2, s2)
    assert abs(motion.displacement((320, 240))[0] - 8.0) < 1.0 and change < 6.0
    cam.clear()
    assert cam.size is None and cam.grey is None and cam.hist is None
