"""The aesthetic warp (§6): mesh, energy, constraints, repairs, and the whole chain."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from adapters.cli import main
from adapters.files import read_elements
from engine import CropSolver, Elements, FeatureLine, SalientObject
from engine.mesh import MeshConfig, build_mesh, locate, mesh_edges, triangle_areas
from engine.pipeline import Recomposer
from engine.synthetic import make_scene, random_elements
from engine.warp import WarpConfig, WarpSolver, elements_in_window

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_frames"
sys.path.insert(0, str(REPO / "tools"))
from eval_warp import measure  # noqa: E402


# ----------------------------------------------------------------------------------
# The mesh
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("edge_length", [15.0, 25.0, 35.0])
def test_mesh_covers_the_frame_with_lines_as_edges(edge_length):
    el = random_elements(np.random.RandomState(int(edge_length)), size_wh=(640, 480), n_objects=2, n_lines=3)
    m = build_mesh(el, config=MeshConfig(edge_length=edge_length))
    areas = triangle_areas(m.vertices, m.triangles)
    assert (areas > 0).all()
    assert areas.sum() == pytest.approx(640 * 480, rel=1e-9)  # the triangles tile the frame
    E = mesh_edges(m.triangles)
    mean_edge = np.hypot(*(m.vertices[E[:, 0]] - m.vertices[E[:, 1]]).T).mean()
    assert 0.7 * edge_length <= mean_edge <= 1.3 * edge_length, mean_edge
    for ln, edges in zip(el.lines, m.line_edges):
        assert len(edges) > 0
        d = np.array(ln.p1) - np.array(ln.p0)
        n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        # every forced edge lies on its feature line
        assert np.abs((m.vertices[np.unique(edges)] - ln.p0) @ n).max() < 1e-6
    # boundary flags agree with the coordinates
    on_left = m.vertices[:, 0] == 0
    assert ((m.boundary & 1) > 0).tolist() == on_left.tolist()


def test_triangles_are_tagged_with_the_object_that_holds_them():
    el = Elements(400, 300, objects=(SalientObject.from_bbox((100, 80, 220, 200)),
                                     SalientObject.from_polygon([(260, 40), (380, 60), (330, 160)])))
    m = build_mesh(el)
    cent = m.vertices[m.triangles].mean(1)
    in_box = (cent[:, 0] > 100) & (cent[:, 0] < 220) & (cent[:, 1] > 80) & (cent[:, 1] < 200)
    assert (m.object_of[in_box & (np.abs(cent[:, 0] - 160) < 50) & (np.abs(cent[:, 1] - 140) < 50)] == 0).all()
    assert ((m.object_of == 0) <= in_box).all()
    assert (m.object_of == 1).sum() > 5


# ----------------------------------------------------------------------------------
# Acceptance on generated scenes and the sample frames
# ----------------------------------------------------------------------------------
def _cases():
    from engine.detect import ElementDetector

    det = ElementDetector()
    rng = np.random.RandomState(606)
    for _ in range(6):
        frame, _ = make_scene(rng)
        yield frame, det.detect(frame).elements
    for f in sorted(SAMPLES.glob("*.json")):
        yield cv2.imread(str(f.with_suffix(".png"))), read_elements(f)


@pytest.fixture(scope="module")
def warps():
    out = []
    crop = CropSolver()
    warp = WarpSolver()
    for frame, el in _cases():
        res = crop.update(el)
        crop.reset()
        W, H = int(el.width), int(el.height)
        el_s = elements_in_window(el, res.window, (W, H))
        x0, y0, x1, y1 = (int(round(v)) for v in res.window.xyxy)
        gray = cv2.cvtColor(cv2.resize(frame[y0:y1, x0:x1], (W, H), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2GRAY)
        for k in (0.8, 1.0, 1.2):
            size = (int(round(W * k)), H)
            r = warp.update(el_s, size, gray=gray)
            out.append((el, el_s, size, r, measure(r, el_s, el)))
    return out


def test_no_result_ever_folds_over(warps):
    for _, _, _, r, m in warps:
        assert r.foldovers == 0 and m["foldovers"] == 0
        assert (triangle_areas(r.target_vertices, r.triangles) > 0).all()


def test_boundary_vertices_lie_exactly_on_the_output_frame(warps):
    for _, _, size, r, m in warps:
        assert m["boundary_off"] == 0.0
        W_U, H_U = size
        assert r.target_vertices[:, 0].min() >= 0 and r.target_vertices[:, 0].max() <= W_U
        assert r.target_vertices[:, 1].min() >= 0 and r.target_vertices[:, 1].max() <= H_U


def test_feature_lines_stay_straight(warps):
    assert max(m["line_dev"] for *_, m in warps) <= 1.0


def test_object_triangles_keep_their_shape(warps):
    assert max(m["aniso"] for *_, m in warps) <= 0.05


def test_retargeting_gives_the_exact_size(warps):
    for _, _, size, r, _ in warps:
        assert r.size_wh == size


def test_objects_move_toward_their_power_points(warps):
    """Measured through the mesh (the centroid's barycentric position in M_S carried to
    M_U): in the median case the distance to the nearest power point is at most 40 % in
    the output of what it was in the input frame."""
    ratios = np.concatenate([m["ratios_in"] for *_, m in warps if m["ratios_in"]])
    assert len(ratios) > 20
    assert np.median(ratios) <= 0.4, np.median(ratios)


def test_the_solve_lowers_its_energy(warps):
    """An unrepaired result is the minimiser: its energy is at most the unwarped one's."""
    solved = [r for *_, r, _ in warps if not any("step" in x or "stiffer" in x for x in r.repairs)]
    assert len(solved) > 10
    for r in solved:
        assert r.energy <= r.energy_before * (1 + 1e-9)


# ----------------------------------------------------------------------------------
# Analytic behaviour
# ----------------------------------------------------------------------------------
def test_a_lone_object_settles_between_its_power_point_and_the_centre():
    """With one small object the composition term (8) has a closed-form optimum:
    (ω_ob·P + ω_vb·C) / (ω_ob + ω_vb) per axis; a stiff enough push gets there."""
    W, H = 640, 480
    el = Elements(W, H, objects=(SalientObject.from_bbox((236, 196, 276, 236), 0.9),))
    cfg = WarpConfig(gain=3000)
    r = WarpSolver(cfg).update(el, (W, H))
    tri, b = locate(r.source_vertices, r.triangles, np.array([[256.0, 216.0]]))
    cu = (b[0][:, None] * r.target_vertices[r.triangles[tri[0]]]).sum(0)
    w_ob, _, w_vb = cfg.weights
    expect = (w_ob * np.array([W / 3, H / 3]) + w_vb * np.array([W / 2, H / 2])) / (w_ob + w_vb)
    assert np.hypot(*(cu - expect)) < 2.0, (cu, expect)


def test_rigid_object_moves_as_a_similarity():
    el = Elements(640, 480, objects=(SalientObject.from_bbox((200, 150, 300, 260)),))
    r = WarpSolver().update(el, (640, 480))
    obj = np.unique(r.triangles[r.object_of == 0])
    A = np.c_[r.source_vertices[obj], np.ones(len(obj))]
    fit, res, *_ = np.linalg.lstsq(A, r.target_vertices[obj], rcond=None)
    assert np.abs(A @ fit - r.target_vertices[obj]).max() < 1e-6
    assert fit[0, 1] == pytest.approx(0, abs=1e-9) and fit[1, 0] == pytest.approx(0, abs=1e-9)
    assert fit[0, 0] == pytest.approx(fit[1, 1], rel=1e-9) == pytest.approx(r.beta, rel=1e-9)


# ----------------------------------------------------------------------------------
# Bad input: a valid result or a clear error, never a fold-over
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name, elements", [
    ("two objects on one power point", Elements(640, 480, objects=(
        SalientObject.from_bbox((150, 120, 190, 160)), SalientObject.from_bbox((230, 170, 270, 210))))),
    ("a line through an object", Elements(640, 480, objects=(SalientObject.from_bbox((250, 180, 350, 300)),),
                                          lines=(FeatureLine.from_points((0, 240), (640, 250)),))),
    ("two lines on one power line", Elements(640, 480, lines=(
        FeatureLine.from_points((0, 140), (640, 150)), FeatureLine.from_points((0, 190), (640, 185))))),
    ("no elements", Elements(640, 480)),
    ("an object filling the frame", Elements(640, 480, objects=(SalientObject.from_bbox((0, 0, 640, 480)),))),
])
@pytest.mark.parametrize("scale", [0.3, 1.0, 3.0])
def test_hard_cases_give_valid_meshes(name, elements, scale):
    r = WarpSolver().update(elements, (int(640 * scale), 480))
    assert r.foldovers == 0 and (triangle_areas(r.target_vertices, r.triangles) > 0).all()
    assert r.size_wh == (int(640 * scale), 480)


def test_a_frame_with_room_for_one_triangle():
    r = WarpSolver(WarpConfig(edge_length=28)).update(Elements(6, 5), (6, 5))
    assert r.foldovers == 0 and len(r.triangles) >= 1


def test_whole_frame_crop_recomposes(tmp_path):
    frame = cv2.imread(str(SAMPLES / "synthetic_road.png"))
    el = Elements(640, 480, objects=(SalientObject.from_bbox((0, 0, 640, 480)),))
    res = Recomposer().run(frame, elements=el)
    assert (res.crop.window.w, res.crop.window.h) == pytest.approx((640, 480))
    assert res.image.shape == (480, 640, 3) and res.warp.foldovers == 0


# ----------------------------------------------------------------------------------
# The command line
# ----------------------------------------------------------------------------------
def test_image_command_contract(tmp_path, capsys):
    img = SAMPLES / "synthetic_seascape.png"
    out = tmp_path / "o.png"
    code = main(["image", str(img), "-o", str(out), "--width-scale", "0.8", "--elements",
                 str(SAMPLES / "synthetic_seascape.json"), "--mesh-out", str(tmp_path / "mesh.json")])
    lines = capsys.readouterr().out.strip().splitlines()
    assert code == 0 and len(lines) == 1
    rec = json.loads(lines[0])
    assert rec["schema"] == 1 and rec["source"] == str(img)
    assert rec["input"] == {"width": 800, "height": 450}
    w = rec["warp"]
    assert (w["width"], w["height"]) == (640, 450) and w["foldovers"] == 0
    assert {"energy_before", "energy", "repairs", "mesh"} <= w.keys()
    mesh = w["mesh"]
    assert len(mesh["source_vertices"]) == len(mesh["target_vertices"])
    picture = cv2.imread(str(out))
    assert picture.shape == (450, 640, 3)
    assert {"crop", "mesh", "warp", "render"} <= rec["timings_ms"].keys()
    assert json.loads((tmp_path / "mesh.json").read_text())["triangles"] == mesh["triangles"]
    for o in rec["elements"]["objects"]:
        assert {"centroid", "bbox", "area", "saliency"} <= o.keys()


def test_image_command_no_warp_size_and_errors(tmp_path, capsys):
    img = SAMPLES / "synthetic_road.png"
    code = main(["image", str(img), "--out-dir", str(tmp_path), "--no-warp", "--size", "300x200",
                 "--json", str(tmp_path / "r.jsonl")])
    assert code == 0
    rec = json.loads((tmp_path / "r.jsonl").read_text())
    assert rec["warp"] is None and cv2.imread(rec["output"]).shape == (200, 300, 3)
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"nope")
    code = main(["image", str(bad), str(img), "--out-dir", str(tmp_path)])
    _, err = capsys.readouterr()
    assert code == 2 and "bad.png" in err and "Traceback" not in err
    assert main(["image", str(img), str(img), "-o", str(tmp_path / "x.png")]) == 2
    with pytest.raises(SystemExit) as e:
        main(["image", str(img), "--width-scale", "9"])
    assert e.value.code == 2


def test_stream_keeps_the_mesh_and_factor_and_agrees_with_a_fresh_solve():
    """A frame whose elements barely moved is solved on the kept mesh by CG
    preconditioned with the kept factor; the result equals a direct solve on that mesh."""
    from engine.synthetic import jitter_elements

    rng = np.random.RandomState(12)
    el = Elements(640, 480, objects=(SalientObject.from_bbox((150, 120, 230, 220), 0.9),),
                  lines=(FeatureLine.from_points((0, 330), (640, 322), 0.7),))
    ws = WarpSolver()
    first = ws.update(el, (640, 480), warm=True)
    assert not first.stats["warm"]
    moved = jitter_elements(el, rng, pixels=2.0)
    warm = ws.update(moved, (640, 480), warm=True)
    assert warm.stats["warm"] and warm.stats["pcg_iterations"] < 30
    assert (warm.source_vertices == first.source_vertices).all()  # the same mesh M_S
    from engine.mesh import Mesh

    mesh = Mesh(640.0, 480.0, first.source_vertices, first.triangles,
                ((first.source_vertices[:, 0] == 0) * 1 + (first.source_vertices[:, 0] == 640) * 2
                 + (first.source_vertices[:, 1] == 0) * 4 + (first.source_vertices[:, 1] == 480) * 8).astype(np.int8),
                first.line_edges, first.object_of)
    direct = WarpSolver().update(moved, (640, 480), mesh=mesh)
    assert direct.repairs == () and warm.foldovers == 0
    assert np.abs(warm.target_vertices - direct.target_vertices).max() < 0.01  # px
    far = ws.update(jitter_elements(moved, rng, pixels=60.0), (640, 480), warm=True)
    assert not far.stats["warm"]  # moved too far: a new mesh


def test_a_stream_reuses_repaired_warps_without_folding():
    """On a hand-held clip the warp is kept, re-solved warm (even when the last frame
    needed a shorter step) or solved anew, and no frame ever folds."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    from bench_stream import _clip

    from engine.stream import StreamConfig, StreamEngine

    eng = StreamEngine(StreamConfig(mode="recompose"), saliency="onnx")
    kinds, warm_steps = set(), 0
    for f in _clip(n=60):
        r = eng.update(f)
        w = eng._warp[0]
        assert w.foldovers == 0 and (triangle_areas(w.target_vertices, w.triangles) > 0).all()
        kinds.add(r.stats["warp"])
        warm_steps += r.stats["warp"] == "warm" and any("step" in x for x in w.repairs)
    assert {"reused", "warm", "computed"} <= kinds
    assert warm_steps >= 1
