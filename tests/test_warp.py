"""The aesthetic warp (§6): mesh, energy, constraints, repairs, and the whole chain."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from adapters.cli import main
from adapters.files import elements_files, read_elements
from conftest import SAMPLES, load_tool, sample_photo
from engine import CropSolver, Elements, FeatureLine, SalientObject
from engine.geometry import frame_sides, side_targets
from engine.mesh import MeshConfig, build_mesh, locate, mesh_edges, triangle_areas
from engine.pipeline import Recomposer
from engine.render import render_warp
from engine.synthetic import camera_clip, make_scene, random_elements
from engine.warp import WarpConfig, WarpSolver, elements_in_window

pytestmark = pytest.mark.slow  # the whole module (pytest -m "not slow" leaves it out)

measure = load_tool("eval_warp").measure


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
    for f in elements_files(SAMPLES):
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


def _boundary_sides(r) -> list:
    """Per side of I_S (left, right, top, bottom): which vertices of M_S lie on it, read
    from the source coordinates (not from the mesh's flags)."""
    Vs = r.source_vertices
    return [Vs[:, axis] == value for _, axis, value in side_targets(r.source_size_wh)]


def test_boundary_vertices_lie_exactly_on_the_output_frame(warps):
    """The result snaps the boundary onto the output frame (an exact 0 of eval_warp's
    measure). Checked here too: each side's vertices keep their order along it (the
    boundary is not folded back on itself), and the corners go to the corners."""
    checked = 0
    for _, _, size, r, m in warps:
        assert m["boundary_off"] == 0.0
        W_U, H_U = size
        Vu = r.target_vertices
        assert Vu[:, 0].min() >= 0 and Vu[:, 0].max() <= W_U
        assert Vu[:, 1].min() >= 0 and Vu[:, 1].max() <= H_U
        left, right, top, bottom = _boundary_sides(r)
        for on, along in ((left, 1), (right, 1), (top, 0), (bottom, 0)):
            order = np.argsort(r.source_vertices[on, along])
            assert (np.diff(Vu[on, along][order]) > 0).all()
        for a, b, corner in ((left, top, (0, 0)), (right, top, (W_U, 0)), (right, bottom, (W_U, H_U)),
                             (left, bottom, (0, H_U))):
            assert (a & b).sum() == 1 and Vu[a & b][0].tolist() == list(corner)
        checked += r.fallback is None
    assert checked >= 10


@pytest.mark.parametrize("out_wh", [(576, 480), (640, 480), (768, 480), (320, 240)])
def test_the_solved_boundary_is_on_the_frame_before_the_snap(out_wh):
    """The solver keeps boundary vertices on their side of the output frame by itself
    (a change of variables: they are not unknowns); the result's snap only removes
    rounding. The solve's own iterate, read from the kept warm state, already has every
    boundary vertex within 1e-9 px of its side, and the snapped result differs from
    it by no more than that."""
    el = Elements(640, 480, objects=(SalientObject.from_bbox((150, 120, 230, 220), 0.9),
                                     SalientObject.from_polygon([(420, 260), (560, 280), (500, 400)], 0.6)),
                  lines=(FeatureLine.from_points((0, 330), (640, 322), 0.7),))
    ws = WarpSolver()
    r = ws.update(el, out_wh, warm=True)
    assert r.fallback is None and ws.warm is not None
    system = ws.warm.system
    inside, _ = system.toward(ws.warm.x)  # what the result is built from (engine.warp.solve)
    V = system.vertices(system.z(inside))
    W_U, H_U = out_wh
    left, right, top, bottom = _boundary_sides(r)
    assert left.sum() > 3 and right.sum() > 3 and top.sum() > 3 and bottom.sum() > 3
    for on, (_, axis, value) in zip((left, right, top, bottom), side_targets(out_wh)):
        assert np.abs(V[on, axis] - value).max() <= 1e-9
    assert np.abs(V - r.target_vertices).max() <= 1e-9
    # and the interior is free: it moved away from the uniform scaling
    uniform = r.source_vertices * [W_U / 640, H_U / 480]
    interior = ~(left | right | top | bottom)
    assert np.abs(V[interior] - uniform[interior]).max() > 1.0


def test_feature_lines_stay_straight(warps):
    assert max(m["line_dev"] for *_, m in warps) <= 1.0


def test_rigid_object_triangles_are_similarities(warps):
    """Inside an object (not spanning the frame) every triangle's map is β·I: the same
    scale along both axes, no shear, whatever the output's aspect (eq. 13)."""
    from engine.distortion import triangle_jacobians

    checked = 0
    for _, _, _, r, _ in warps:
        if r.fallback is not None or r.rigid is None or not r.rigid.any():
            continue
        J = triangle_jacobians(r.source_vertices, r.target_vertices, r.triangles[r.rigid])
        assert np.abs(J - r.beta * np.eye(2)).max() < 1e-6 * max(1.0, r.beta)
        checked += 1
    assert checked >= 10


def test_every_warp_stays_within_the_distortion_limits(warps):
    """The bounds hold by construction: every deformable triangle within the limits, no
    fold-over; keeping I_S's aspect, nothing at all is stretched beyond 1.2x."""
    from engine.distortion import distortion
    from engine.warp_system import limits

    cfg = WarpConfig()
    for _, el_s, size, r, _ in warps:
        sx, sy = size[0] / el_s.width, size[1] / el_s.height
        r_max, (lo, hi), _ = limits(cfg, (sx, sy))
        free = ~r.rigid if r.rigid is not None else np.ones(len(r.triangles), bool)
        d = distortion(r.source_vertices, r.target_vertices, r.triangles[free], (sx, sy))
        assert d.foldovers == 0
        # exact when the uniform scaling is feasible (the ratio test); retargeting, within
        # the check's tolerance of OSQP's iterate
        tol = 1e-6 if sx == sy else 0.02
        assert d.max_anisotropy <= r_max + tol and lo - tol <= d.min_scale and d.max_scale <= hi + tol
        if size == (el_s.width, el_s.height):
            assert r.distortion.max_anisotropy <= cfg.max_anisotropy + 1e-6
            assert r.distortion.stretched_share == 0.0


def test_retargeting_gives_the_exact_size(warps):
    """The output mesh spans exactly the requested size (its extremes are the frame's
    edges, its triangles tile it) and the rendered picture has that shape."""
    rendered = 0
    for _, el_s, size, r, _ in warps:
        W_U, H_U = size
        Vu = r.target_vertices
        assert Vu[:, 0].min() == 0 and Vu[:, 0].max() == W_U and Vu[:, 1].min() == 0 and Vu[:, 1].max() == H_U
        assert triangle_areas(Vu, r.triangles).sum() == pytest.approx(W_U * H_U, rel=1e-9)
        left, right, top, bottom = _boundary_sides(r)
        assert (Vu[left, 0] == 0).all() and (Vu[right, 0] == W_U).all()
        assert (Vu[top, 1] == 0).all() and (Vu[bottom, 1] == H_U).all()
        if rendered < 3 and r.fallback is None:
            src = np.zeros((int(el_s.height), int(el_s.width), 3), np.uint8)
            out = render_warp(src, r.source_vertices, Vu, r.triangles, size)
            assert out.shape == (H_U, W_U, 3)
            rendered += 1
    assert rendered == 3
    assert sum(size[0] != el_s.width for _, el_s, size, _, _ in warps) >= 10  # retargeted, not only kept


def test_a_shown_warp_brings_the_elements_closer(warps):
    """A warp is shown only if it removes at least ``min_gain`` of the composition energy
    the crop leaves; else the result is the crop alone (the uniform scaling) and says why.
    Measured independently through the mesh: the objects come closer to their power
    points in the median case."""
    shown = [(el_s, r, m) for _, el_s, _, r, m in warps if r.fallback is None]
    kept = [r for _, _, _, r, _ in warps if r.fallback is not None]
    assert len(shown) >= 10
    for r in kept:
        assert "crop is shown alone" in r.fallback and len(r.triangles) == 2
        assert r.distortion.max_anisotropy == pytest.approx(1.0)
    ratios = np.concatenate([m["ratios"] for *_, m in shown if m["ratios"]])
    assert np.median(ratios) < 0.95, np.median(ratios)


def test_a_warp_with_nothing_to_gain_says_so_without_a_negative_share():
    """A horizon already on the upper thirds line leaves the warp nothing to remove: the
    crop is shown alone, and the reason gives the share as "under 1%" (rounding a share
    at or under zero gave "only 0%" or "only -0%")."""
    W, H = 640, 480
    el = Elements(W, H, lines=(FeatureLine.from_points((0, H / 3), (W, H / 3), 1.0),))
    r = WarpSolver().update(el, (W, H))
    assert r.fallback is not None and "crop is shown alone" in r.fallback
    assert "remove under 1% of the composition energy" in r.fallback and "-0%" not in r.fallback


def test_the_solve_lowers_its_energy(warps):
    """Keeping I_S's aspect the uniform scaling is feasible, so the bounded optimum's
    energy (eq. 11) is at most the unwarped one's."""
    solved = [r for _, el_s, size, r, _ in warps if r.fallback is None and size == (el_s.width, el_s.height)]
    assert len(solved) >= 5
    for r in solved:
        assert r.energy <= r.energy_before * (1 + 1e-9)


def test_the_bounded_optimum_is_near_a_tight_solve():
    """OSQP stops at ``eps``: the composition it reaches is most of what a solve to 1e-7
    reaches, with the same mesh, and the tight solve is within the limits too."""
    from adapters.files import read_elements

    el = read_elements(SAMPLES / "coffee.json")
    win = CropSolver().update(el).window
    el_s = elements_in_window(el, win, (int(el.width), int(round(el.width * win.h / win.w))))
    size = (int(el_s.width), int(el_s.height))
    loose = WarpSolver().update(el_s, size)
    tight = WarpSolver(WarpConfig(eps=1e-7)).update(el_s, size)
    assert loose.fallback is None and tight.fallback is None
    e0 = loose.energy_before
    assert (e0 - loose.energy) >= 0.8 * (e0 - tight.energy)
    assert tight.distortion.max_anisotropy <= WarpConfig().max_anisotropy + 1e-6


# ----------------------------------------------------------------------------------
# Analytic behaviour
# ----------------------------------------------------------------------------------
def test_a_lone_object_settles_between_its_power_point_and_the_centre():
    """With one small object the composition term (8) has a closed-form optimum:
    (ω_ob·P + ω_vb·C) / (ω_ob + ω_vb) per axis; with wide limits and a stiff enough push
    the warp gets there."""
    W, H = 640, 480
    el = Elements(W, H, objects=(SalientObject.from_bbox((236, 196, 276, 236), 0.9),))
    cfg = WarpConfig(gain=3000, max_anisotropy=2.0, scale_range=(0.5, 4.0), max_rotation=0.45, eps=1e-7,
                     protect_margin=0.0, min_gain=0.0)
    r = WarpSolver(cfg).update(el, (W, H))
    tri, b = locate(r.source_vertices, r.triangles, np.array([[256.0, 216.0]]))
    cu = (b[0][:, None] * r.target_vertices[r.triangles[tri[0]]]).sum(0)
    w_ob, _, w_vb = cfg.weights
    expect = (w_ob * np.array([W / 3, H / 3]) + w_vb * np.array([W / 2, H / 2])) / (w_ob + w_vb)
    assert np.hypot(*(cu - expect)) < 2.0, (cu, expect)


def test_a_lone_object_travels_as_far_as_the_bounds_let_it():
    """The default limits bound each triangle's stretch along x by ``1 + 2·k_e``
    (J' = diag(1 + ε, 1) has e = ε/2): an object can travel at most 2·k_e of the
    background beside it, and a push toward a far power point uses a fair share of it."""
    W, H = 640, 480
    el = Elements(W, H, objects=(SalientObject.from_bbox((290, 210, 330, 250), 0.9),))
    r = WarpSolver().update(el, (W, H))
    c = np.array([310.0, 230.0])
    tri, b = locate(r.source_vertices, r.triangles, c[None])
    cu = (b[0][:, None] * r.target_vertices[r.triangles[tri[0]]]).sum(0)
    reach = 2 * WarpConfig().bounds.k_e * c  # the background left of and above the object
    moved = c - cu  # toward (W/3, H/3)
    assert (moved <= reach + 1.0).all(), (moved, reach)
    assert (moved >= 0.25 * reach).all(), (moved, reach)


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
    if scale != 1.0:  # beyond max_retarget: the crop alone, and why
        assert r.fallback is not None and "aspect" in r.fallback


def test_a_frame_with_room_for_one_triangle():
    r = WarpSolver(WarpConfig(edge_length=28)).update(Elements(6, 5), (6, 5))
    assert r.foldovers == 0 and len(r.triangles) >= 1


def test_whole_frame_crop_recomposes(tmp_path):
    frame = sample_photo("synthetic_road")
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


def test_image_command_says_how_much_it_enlarges_the_crop(tmp_path, capsys):
    """synthetic_road's crop is half the frame wide and the output is the frame's width:
    the JSON's ``enlargement`` is the output's pixels per window pixel (2) and stderr
    notes it; at ``--size`` the window's own size it is 1 and nothing is noted."""
    img = SAMPLES / "synthetic_road.png"
    el = str(SAMPLES / "synthetic_road.json")
    code = main(["image", str(img), "-o", str(tmp_path / "a.png"), "--elements", el])
    out, err = capsys.readouterr()
    rec = json.loads(out)
    c = rec["crop"]
    H_U, W_U = cv2.imread(str(tmp_path / "a.png")).shape[:2]
    assert code == 0 and rec["enlargement"] == pytest.approx(max(W_U / c["w"], H_U / c["h"]), abs=1e-3)
    assert rec["enlargement"] >= 1.5 and f"enlarges its crop {rec['enlargement']:.1f}x" in err
    size = f"{round(c['w'])}x{round(c['h'])}"
    code = main(["image", str(img), "-o", str(tmp_path / "b.png"), "--elements", el, "--size", size])
    out, err = capsys.readouterr()
    assert code == 0 and json.loads(out)["enlargement"] == pytest.approx(1.0, abs=0.01) and "enlarges" not in err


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


def test_stream_keeps_the_mesh_and_qp_and_agrees_with_a_fresh_solve():
    """A frame whose elements barely moved is solved on the kept mesh by the kept OSQP
    (only its targets change, so its KKT factorisation stays), warm-started; the result
    is, within OSQP's tolerance, that of a solve from scratch on that mesh."""
    from engine.mesh import Mesh
    from engine.synthetic import jitter_elements

    rng = np.random.RandomState(12)
    el = Elements(640, 480, objects=(SalientObject.from_bbox((150, 120, 230, 220), 0.9),),
                  lines=(FeatureLine.from_points((0, 330), (640, 322), 0.7),))
    ws = WarpSolver()
    first = ws.update(el, (640, 480), warm=True)
    assert not first.stats["warm"] and first.fallback is None
    qp = ws.warm.qp
    moved = jitter_elements(el, rng, pixels=2.0)
    warm = ws.update(moved, (640, 480), warm=True)
    assert warm.stats["warm"] and ws.warm.qp is qp  # the same OSQP object: its factorisation kept
    assert warm.stats["iterations"] < first.stats["iterations"]
    assert (warm.source_vertices == first.source_vertices).all()  # the same mesh M_S
    mesh = Mesh(640.0, 480.0, first.source_vertices, first.triangles, frame_sides(first.source_vertices, (640, 480)),
                first.line_edges, first.object_of)
    direct = WarpSolver(WarpConfig(eps=1e-7)).update(moved, (640, 480), mesh=mesh)
    assert np.abs(warm.target_vertices - direct.target_vertices).max() < 0.01 * 640  # 1 % of the frame
    far = ws.update(jitter_elements(moved, rng, pixels=60.0), (640, 480), warm=True)
    assert not far.stats["warm"]  # moved too far: a new mesh


def test_a_stream_keeps_its_warps_within_the_limits():
    """On a hand-held clip the warp is reused, re-solved warm or solved anew, and every
    frame's mesh is within the distortion limits, never folded."""
    from engine.stream import StreamConfig, StreamEngine

    frames, _ = camera_clip(sample_photo("astronaut"), (20.0, 60.0, 360.0), (150.0, 120.0, 300.0), n=60)
    eng = StreamEngine(StreamConfig(mode="recompose"), saliency="onnx")
    kinds = set()
    for f in frames + frames[::-1]:  # there and back, as benchmarks/bench_stream.py plays it
        r = eng.update(f)
        w = r.warp  # the warp rendered into the frame's picture (a blend while one runs)
        assert w is not None and r.image is not None
        assert w.foldovers == 0 and (triangle_areas(w.target_vertices, w.triangles) > 0).all()
        assert w.distortion.max_anisotropy <= WarpConfig().max_anisotropy + 1e-6
        kinds.add(r.stats["warp"])
    assert {"reused", "warm", "computed"} <= kinds
