"""Objects are whole subjects (engine/objects.py, issue 11 item 1), on generated pictures
whose truth is known: a striped or plain subject of one strong colour over sky and
ground, a person of three colours, several subjects, a road across the frame, and a
close-up portrait cut from the astronaut picture."""

from __future__ import annotations

import math
from contextlib import nullcontext

import cv2
import numpy as np
import pytest

from conftest import SAMPLES, load_tool, sample_photo
from engine.detect import DetectConfig, ElementDetector
from engine.objects import colour_saliency, find_objects, hull_mask, working_size
from engine.saliency.registry import make_saliency

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out)

box_iou = load_tool("eval_elements").box_iou

STRONG = {"red": (40, 40, 220), "yellow": (30, 200, 240), "magenta": (200, 60, 200), "blue": (200, 110, 20),
          "orange": (20, 120, 240), "white": (235, 235, 235)}


@pytest.fixture(scope="module")
def detector(gbvs):
    return ElementDetector(gbvs, DetectConfig(faces=False))


def _backdrop(rng, W, H, horizon_y, *, noise=3.0):
    """Sky darkening towards a (slightly tilted) horizon over textured ground."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    slope = math.tan(math.radians(rng.uniform(-5, 5)))
    below = yy > horizon_y + (xx - W / 2) * slope
    sky = np.array([rng.uniform(190, 250), rng.uniform(150, 200), rng.uniform(90, 150)], np.float32)
    sky = sky[None, None] * (1 - 0.25 * (yy / H))[..., None]
    ground = np.array([rng.uniform(40, 90), rng.uniform(80, 130), rng.uniform(50, 90)], np.float32)
    tex = cv2.resize(rng.normal(0, 1, (H // 8, W // 8)).astype(np.float32), (W, H), interpolation=cv2.INTER_CUBIC)
    ground = ground[None, None] + 8 * tex[..., None]
    return np.where(below[..., None], ground, sky) + rng.normal(0, noise, (H, W, 3)).astype(np.float32)


def _striped_ellipse_scene(rng, W=640, H=480):
    """A striped ellipse of one strong colour (stripes of it and a darker shade of it),
    10–30% of the frame, anywhere (often across the horizon); the frame and the truth
    mask."""
    img = _backdrop(rng, W, H, rng.uniform(0.35, 0.65) * H)
    frac = rng.uniform(0.1, 0.3)
    aspect = math.exp(rng.uniform(-0.5, 0.5))
    a = min(math.sqrt(frac * W * H / (math.pi * aspect)), 0.42 * W)
    b = min(a * aspect, 0.42 * H)
    cx, cy = rng.uniform(a + 0.04 * W, W - a - 0.04 * W), rng.uniform(b + 0.04 * H, H - b - 0.04 * H)
    mask = np.zeros((H, W), np.uint8)
    cv2.ellipse(mask, (round(cx), round(cy)), (round(a), round(b)), rng.uniform(0, 180), 0, 360, 1, -1)
    colour = np.array(STRONG[list(STRONG)[rng.randint(len(STRONG))]], np.float32)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    t = rng.uniform(0, np.pi)
    stripes = (np.floor((xx * math.cos(t) + yy * math.sin(t)) / rng.uniform(10, 24)) % 2)[..., None]
    paint = colour * (1 - 0.45 * stripes)
    img = np.where(mask[..., None] > 0, paint + rng.normal(0, 3, paint.shape), img)
    return np.clip(img, 0, 255).astype(np.uint8), mask > 0


def _bbox(mask):
    ys, xs = np.nonzero(mask)
    return float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)


def _inside(a, b, tol=0.0) -> bool:
    """Box a lies inside box b."""
    return a[0] >= b[0] - tol and a[1] >= b[1] - tol and a[2] <= b[2] + tol and a[3] <= b[3] + tol


# ----------------------------------------------------------------------------------
# One object per subject, with a mask that follows it
# ----------------------------------------------------------------------------------
def test_striped_ellipse_of_one_strong_colour_is_one_object(detector):
    """20 seeded striped ellipses: the most salient object has box IoU >= 0.6 with the
    subject in at least 90% of them, and no other object overlaps it (a fragment)."""
    rng = np.random.RandomState(2376609660)
    found = fragments = 0
    ious = []
    for _ in range(20):
        frame, mask = _striped_ellipse_scene(rng)
        truth = _bbox(mask)
        objs = detector.detect(frame).elements.objects
        iou = box_iou(objs[0].bbox, truth) if objs else 0.0
        ious.append(round(iou, 2))
        found += iou >= 0.6
        fragments += sum(box_iou(o.bbox, truth) >= 0.1 for o in objs[1:])
    assert found >= 18, ious
    assert fragments == 0, ious


def test_masks_follow_the_subject(gbvs):
    """The object's mask against the painted one, both at the working size: mask IoU
    >= 0.8 in at least 90% of 20 striped ellipses (a mask made of segment cells or of the
    saliency blob would not be; the blob alone reaches 0.5–0.7 here)."""
    rng = np.random.RandomState(11)
    ious = []
    for _ in range(20):
        frame, mask = _striped_ellipse_scene(rng)
        objs = find_objects(frame, gbvs(frame))
        h, w = working_size(frame.shape, DetectConfig().object_side)
        truth = cv2.resize(mask.astype(np.uint8), (w, h), interpolation=cv2.INTER_AREA) > 0
        m = objs[0][0] if objs else np.zeros((h, w), bool)
        ious.append((m & truth).sum() / max(1, (m | truth).sum()))
    ious = np.array(ious)
    assert np.mean(ious >= 0.8) >= 0.9, np.round(ious, 2)


def test_a_person_of_three_colours_is_one_object(detector):
    """A standing person (skin head, a shirt of a strong colour, dark trousers) on the
    ground: one object from the head to the feet (box IoU >= 0.6) in at least 8 of 10
    scenes; the shirt alone would reach about 0.35."""
    rng = np.random.RandomState(5)
    hits, ious = 0, []
    W, H = 640, 480
    for _ in range(10):
        horizon = rng.uniform(0.35, 0.5) * H
        img = _backdrop(rng, W, H, horizon)
        ph = rng.uniform(0.35, 0.55) * H
        pw = 0.4 * ph
        cx, top = rng.uniform(0.2 * W, 0.8 * W), rng.uniform(horizon - 0.4 * ph, H - ph - 10)
        lab = np.zeros((H, W), np.uint8)
        cv2.rectangle(lab, (round(cx - pw / 2), round(top + 0.2 * ph)), (round(cx + pw / 2), round(top + 0.6 * ph)), 1, -1)
        cv2.rectangle(lab, (round(cx - 0.35 * pw), round(top + 0.6 * ph)), (round(cx - 0.05 * pw), round(top + ph)), 3, -1)
        cv2.rectangle(lab, (round(cx + 0.05 * pw), round(top + 0.6 * ph)), (round(cx + 0.35 * pw), round(top + ph)), 3, -1)
        cv2.circle(lab, (round(cx), round(top + 0.1 * ph)), round(0.1 * ph), 2, -1)
        shirt = np.array(list(STRONG.values())[rng.randint(5)], np.float32)  # not white
        for k, c in ((1, shirt), (2, (120, 150, 205)), (3, (110, 60, 40))):
            img[lab == k] = c
        frame = np.clip(img, 0, 255).astype(np.uint8)
        truth = _bbox(lab > 0)
        objs = detector.detect(frame).elements.objects
        iou = box_iou(objs[0].bbox, truth) if objs else 0.0
        ious.append(round(iou, 2))
        hits += iou >= 0.6
    assert hits >= 8, ious


def _several_subjects_scene(rng, n, W=640, H=480):
    """``n`` ellipses of different strong colours, of about equal size (4–8% of the
    frame each), apart from each other; the frame and their boxes."""
    img = _backdrop(rng, W, H, rng.uniform(0.35, 0.65) * H)
    boxes, colours = [], rng.permutation(list(STRONG))[:n]
    while len(boxes) < n:
        a = math.sqrt(rng.uniform(0.04, 0.08) * W * H / math.pi) * rng.uniform(0.8, 1.25)
        b = rng.uniform(0.04, 0.08) * W * H / (math.pi * a)
        cx, cy = rng.uniform(a + 10, W - a - 10), rng.uniform(b + 10, H - b - 10)
        box = (cx - a, cy - b, cx + a, cy + b)
        if all(box[2] + 20 < o[0] or o[2] + 20 < box[0] or box[3] + 20 < o[1] or o[3] + 20 < box[1] for o in boxes):
            cv2.ellipse(img, (round(cx), round(cy)), (round(a), round(b)), 0, 0, 360, STRONG[colours[len(boxes)]], -1)
            boxes.append(box)
    return np.clip(img, 0, 255).astype(np.uint8), boxes


def test_several_subjects_are_several_objects_none_inside_another(gbvs):
    """12 scenes of two or three equal subjects: at least 70% of the subjects are each
    matched by an object (box IoU >= 0.6; the segment-growing detector matched 40%), and
    no object's box lies inside another's (a part of a subject is not an object of its
    own); the sample photographs too."""
    rng = np.random.RandomState(3)
    det = ElementDetector(gbvs, DetectConfig(faces=False))
    matched = total = pairs = 0
    for i in range(12):
        frame, boxes = _several_subjects_scene(rng, 2 + i % 2)
        objs = det.detect(frame).elements.objects
        total += len(boxes)
        matched += sum(any(box_iou(o.bbox, b) >= 0.6 for o in objs) for b in boxes)
        for a in objs:
            for b in objs:
                if a is not b:
                    assert not _inside(a.bbox, b.bbox), (a.bbox, b.bbox)
                    pairs += 1
    assert matched >= 0.7 * total, (matched, total)
    assert pairs >= 12  # several objects were there to compare
    det = ElementDetector(gbvs)
    for path in sorted(SAMPLES.glob("*.png")):
        objs = det.detect(cv2.imread(str(path))).elements.objects
        for a in objs:
            for b in objs:
                assert a is b or not _inside(a.bbox, b.bbox), (path.name, a.bbox, b.bbox)


def test_a_close_up_portrait_is_one_object():
    """The astronaut's head cut out and enlarged to 640 x 480 (a face filling most of the
    frame): one object, marked as a face, holding the face's box; no eyes, mouth or ear
    as objects of their own."""
    img = sample_photo("astronaut")
    frame = cv2.resize(img[0:250, 110:350], (640, 667))[93:573]
    res = ElementDetector(make_saliency("gbvs")).detect(frame)
    assert res.faces >= 1
    objs = res.elements.objects
    assert len(objs) == 1, [(o.bbox, o.extra) for o in objs]
    face_box = objs[0].extra["face_box"]
    assert objs[0].extra.get("face") and _inside(face_box, objs[0].bbox, tol=1.0)
    assert objs[0].saliency >= 0.95


def test_a_face_joins_the_person_around_it(gbvs):
    """In the astronaut picture the face and the orange suit below it are one object
    (the person), which reaches from the hair to the bottom of the frame."""
    frame = sample_photo("astronaut")
    objs = ElementDetector(gbvs).detect(frame).elements.objects
    faces = [o for o in objs if o.extra.get("face")]
    assert len(faces) == 1
    x0, y0, x1, y1 = faces[0].bbox
    fx0, fy0, fx1, fy1 = faces[0].extra["face_box"]
    assert y0 <= fy0 and y1 >= 0.9 * frame.shape[0]  # the suit reaches the bottom edge
    assert box_iou(faces[0].bbox, (20, 14, 370, 512)) >= 0.6  # labels.json's person


# ----------------------------------------------------------------------------------
# The backdrop and lines
# ----------------------------------------------------------------------------------
def test_backdrop_colours_are_damped_and_a_subjects_colour_fills_it():
    """colour_saliency: a horizon's glow lights the sky and the ground along it, but their
    colours run along both sides of the frame, so they get none; a red square lit only
    along its outline gets its outline's saliency all over."""
    H, W = 120, 160
    small = np.zeros((H, W, 3), np.uint8)
    small[:60] = (230, 190, 150)
    small[60:] = (50, 100, 60)
    small[20:50, 100:130] = (40, 40, 220)
    sal = np.zeros((H, W), np.float32)
    sal[50:70] = 0.8  # the glow along the horizon
    sal[20:50, 100] = sal[20:50, 129] = sal[20, 100:130] = sal[49, 100:130] = 1.0
    cs, back = colour_saliency(small, sal)
    assert cs[35, 115] > 0.9  # the square's inside, unlit in the map
    assert cs[58, 40] < 0.05 and cs[62, 40] < 0.05  # sky and ground in the glow
    assert back[10, 10] == 1.0 and back[100, 10] == 1.0 and back[35, 115] == 0.0


def _street(seed: int, W: int = 640, H: int = 480):
    """A street: dark textured houses up to the top at both sides (the left one taller),
    a pale sky between them, a textured road, and a red door: the sky reaches neither
    side, so rule 2 cannot call it backdrop. The door's box."""
    rng = np.random.RandomState(seed)
    yy = np.arange(H, dtype=np.float32)[:, None, None]
    f = np.clip(np.array([235, 232, 228], np.float32) - 0.03 * yy, 0, 255).repeat(W, 1).astype(np.uint8)
    house = (rng.randint(0, 40, (H, 200, 3)) + np.array([40, 55, 110])).astype(np.uint8)
    f[:, :200] = house
    f[60:, W - 200:] = house[60:]
    f[300:] = (rng.randint(0, 50, (H - 300, W, 3)) + np.array([90, 95, 100])).astype(np.uint8)
    door = (260, 200, 361, 331)
    cv2.rectangle(f, door[:2], (door[2] - 1, door[3] - 1), (40, 40, 200), -1)
    return f, door


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("mirror", [False, True])
def test_the_sky_between_houses_is_not_an_object(detector, seed, mirror):
    """Rule 7: without it the pale sky between the houses is the one object (its box from
    the top of the frame down past the door); with it the door is found."""
    frame, door = _street(seed)
    if mirror:
        frame, door = frame[:, ::-1].copy(), (640 - door[2], door[1], 640 - door[0], door[3])
    objs = detector.detect(frame).elements.objects
    assert objs, "the door is found"
    assert box_iou(objs[0].bbox, door) >= 0.8
    assert all(o.bbox[1] > 100 for o in objs)  # nothing reaches up into the sky


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("shape", ["balloon", "block"])
def test_a_light_figure_on_the_sky_cut_by_the_top_is_an_object(detector, shape, seed):
    """Rule 7 keeps a figure on the sky: a white balloon or block cut by the top of the
    frame is smooth, light and neutral itself (inside the sky mask), but the sky around
    it is another colour. (Dropping it as sky lost it altogether.)"""
    rng = np.random.RandomState(seed)
    H, W = 480, 640
    yy = np.arange(H, dtype=np.float32)[:, None, None]
    frame = np.clip(np.array([225, 170, 110], np.float32) - 0.05 * yy, 0, 255).repeat(W, 1).astype(np.uint8)
    frame[320:] = (rng.randint(0, 40, (H - 320, W, 3)) + np.array([40, 110, 60])).astype(np.uint8)
    if shape == "balloon":
        cv2.ellipse(frame, (300, 40), (110, 130), 0, 0, 360, (240, 240, 240), -1)
        truth = (190, 0, 411, 171)
    else:
        cv2.rectangle(frame, (220, 0), (440, 200), (235, 235, 235), -1)
        truth = (220, 0, 441, 201)
    objs = detector.detect(frame).elements.objects
    assert objs and box_iou(objs[0].bbox, truth) >= 0.8


def _u_and_disc(seed: int):
    """A magenta band bent into a U (its opening down) beside a red disc of a third of
    its area, on a plain light frame, and a saliency map lighting both alike: the frame,
    the map, and both masks at the object stage's working size (128 x 96)."""
    rng = np.random.RandomState(seed)
    H, W = 480, 640
    frame = np.clip(rng.normal(200, 4, (H, W, 3)), 0, 255).astype(np.uint8)
    u = np.zeros((H, W), np.uint8)
    cv2.rectangle(u, (40, 100), (339, 359), 1, -1)
    cv2.rectangle(u, (80, 140), (299, 359), 0, -1)
    disc = np.zeros((H, W), np.uint8)
    cv2.circle(disc, (490, 230), 60, 1, -1)
    frame[u > 0], frame[disc > 0] = (200, 60, 200), (40, 40, 220)
    sal = cv2.GaussianBlur((u | disc).astype(np.float32), (0, 0), 3)
    small = [cv2.resize(m, (128, 96), interpolation=cv2.INTER_AREA) > 0 for m in (u, disc)]
    return frame, sal, *small


def _share(a: np.ndarray, b: np.ndarray) -> float:
    return np.count_nonzero(a & b) / max(1, np.count_nonzero(a | b))


@pytest.mark.parametrize("seed", [0, 1])
def test_a_compact_subject_outranks_a_larger_bent_band(seed, monkeypatch):
    """Rule 8: the U stands out as much as the disc and has three times its area, but
    fills under half of its hull; the disc comes first, the U second. Without the rule
    (solidity to the power 0) the U comes first."""
    import engine.objects as objects

    frame, sal, u, disc = _u_and_disc(seed)
    objs = find_objects(frame, sal)
    assert len(objs) == 2
    assert _share(objs[0][0], disc) >= 0.8 and _share(objs[1][0], u) >= 0.8
    assert np.count_nonzero(objs[1][0]) > 2 * np.count_nonzero(objs[0][0])
    monkeypatch.setattr(objects, "_COMPACTNESS", 0.0)
    objs = find_objects(frame, sal)
    assert _share(objs[0][0], u) >= 0.8 and _share(objs[1][0], disc) >= 0.8


def test_the_sky_mask_holds_the_sky_and_not_the_houses_or_the_road():
    from engine.objects import _sharpness_map, reduced_frame, sky_mask

    frame, _ = _street(3)
    small = reduced_frame(frame)
    sky = sky_mask(cv2.cvtColor(small, cv2.COLOR_BGR2LAB), _sharpness_map(small))
    h, w = sky.shape
    k = w / 640
    assert sky[: int(150 * k), int(220 * k):int(420 * k)].mean() > 0.95  # the sky above the door
    assert not sky[:, : int(190 * k)].any() and not sky[int(70 * k):, int(450 * k):].any()  # the houses
    assert not sky[int(310 * k):].any()  # the road
    # a warm sky (a sunset) is not taken for a cool one: no sky at all
    warm = frame.copy()
    warm[:300, 200:440] = warm[:60, 440:] = (120, 170, 240)
    small = reduced_frame(warm)
    assert sky_mask(cv2.cvtColor(small, cv2.COLOR_BGR2LAB), _sharpness_map(small)) is None


def test_a_road_across_the_frame_is_a_line_not_an_object(gbvs):
    """A grey road from corner to corner and a small tree: the road gives a feature line
    along it and no object, and the tree is the object."""
    frame = sample_photo("synthetic_road")
    res = ElementDetector(gbvs, DetectConfig(faces=False)).detect(frame)
    objs = res.elements.objects
    assert objs and box_iou(objs[0].bbox, (431, 104, 484, 191)) >= 0.5  # labels.json's tree
    assert all(o.bbox[2] - o.bbox[0] < 0.5 * frame.shape[1] for o in objs)
    along = [ln for ln in res.elements.lines if ln.extra.get("from_object") and ln.length > 0.6 * frame.shape[1]]
    assert along


def test_mirroring_the_frame_mirrors_the_objects(detector):
    """The rules are left-right symmetric: the mirrored frame's most salient object is the
    mirror of the frame's (box IoU >= 0.9)."""
    rng = np.random.RandomState(21)
    for _ in range(4):
        frame, _ = _striped_ellipse_scene(rng)
        a = detector.detect(frame).elements.objects[0].bbox
        b = detector.detect(frame[:, ::-1].copy()).elements.objects[0].bbox
        W = frame.shape[1]
        assert box_iou(a, (W - b[2], b[1], W - b[0], b[3])) >= 0.9, (a, b)


def test_a_flat_map_or_a_flat_frame_gives_no_object(gbvs):
    frame, _ = _striped_ellipse_scene(np.random.RandomState(1))
    assert find_objects(frame, np.zeros(frame.shape[:2], np.float32)) == []
    assert find_objects(frame, np.full(frame.shape[:2], 0.7, np.float32)) == []
    flat = np.full((240, 320, 3), 128, np.uint8)
    assert find_objects(flat, gbvs(flat)) == []


@pytest.mark.parametrize("options, expectation", [
    ({}, nullcontext()),
    ({"backdrop_share": 0.0}, pytest.raises(ValueError, match="backdrop_share")),
    ({"keep_ratio": 1.5}, pytest.raises(ValueError, match="keep_ratio")),
    ({"levels": 0}, pytest.raises(ValueError, match="levels")),
    ({"object_side": 8}, pytest.raises(ValueError, match="object_side")),
])
def test_config_is_checked(options, expectation):
    with expectation:
        DetectConfig(**options)


def test_the_hull_of_the_outer_outlines_is_the_hull_of_all_pixels():
    """Rules 6 and 8 (and a face's person) fill the convex hull of an object's outer
    outlines (``hull_mask``) instead of that of every pixel: on random blobs, ellipses,
    lines and single pixels (several pieces, holes) the filled hulls are the same, pixel
    for pixel, and hold the whole mask."""
    rng = np.random.RandomState(5)
    for _ in range(400):
        m = (cv2.GaussianBlur(rng.rand(96, 128).astype(np.float32), (0, 0), rng.uniform(0.7, 6))
             > rng.uniform(0.45, 0.56)).astype(np.uint8)
        if rng.rand() < 0.3:
            m[:] = 0
            cv2.ellipse(m, (rng.randint(128), rng.randint(96)), (rng.randint(1, 50), rng.randint(1, 40)),
                        rng.uniform(0, 180), 0, 360, 1, -1)
        if rng.rand() < 0.2:
            m[rng.randint(96), :] = 1
        if rng.rand() < 0.1:
            m[:] = 0
            m[rng.randint(96), rng.randint(128)] = 1
        if not m.any():
            continue
        every = np.zeros_like(m)
        cv2.fillConvexPoly(every, cv2.convexHull(cv2.findNonZero(m)), 1)
        np.testing.assert_array_equal(hull_mask(m), every > 0)
        assert not (m.view(bool) & ~hull_mask(m.view(bool))).any()  # it holds the whole mask


def test_a_reduced_frame_handed_over_gives_the_same_objects(gbvs):
    """find_objects(small=reduced_frame(frame)) finds what it finds reducing the frame
    itself; a copy of another size is refused."""
    from engine.objects import reduced_frame

    frame, _ = _striped_ellipse_scene(np.random.RandomState(3))
    sal = gbvs(frame)
    own = find_objects(frame, sal)
    given = find_objects(frame, sal, small=reduced_frame(frame))
    assert len(own) == len(given) > 0
    for (m0, s0), (m1, s1) in zip(own, given):
        np.testing.assert_array_equal(m0, m1)
        assert s0 == s1
    with pytest.raises(ValueError, match="working size"):
        find_objects(frame, sal, small=frame[::2, ::2])
