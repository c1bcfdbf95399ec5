"""Acceptance figures of the warp (issue 4) on generated scenes and the sample frames.

    python tools/eval_warp.py [--scenes N] [--scales 0.8,1,1.2]

For every result: fold-overs, boundary vertices off the output frame, feature-line
vertices off their fitted output line, object triangles' |s_x/s_y - 1|, the output
size, and how far objects travel toward their nearest power point (distance in the
output over distance in the input frame, through the mesh).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from engine import CropSolver
from engine.mesh import locate, triangle_areas
from engine.warp import WarpSolver, elements_in_window
from engine.synthetic import make_scene

REPO = Path(__file__).resolve().parents[1]


def measure(res, el_s, el_in=None, window=None) -> dict:
    """The acceptance measurements of one warp result."""
    W_U, H_U = res.size_wh
    Vs, Vu, T = res.source_vertices, res.target_vertices, res.triangles
    a_u = triangle_areas(Vu, T)
    fold = int(np.count_nonzero(a_u <= 0))
    W_S, H_S = res.source_size_wh
    # boundary: vertices of M_S on the frame must sit exactly on the output frame
    off = 0.0
    on = [(Vs[:, 0] == 0, 0, 0.0), (Vs[:, 0] == W_S, 0, W_U), (Vs[:, 1] == 0, 1, 0.0), (Vs[:, 1] == H_S, 1, H_U)]
    for mask, axis, val in on:
        if mask.any():
            off = max(off, float(np.abs(Vu[mask, axis] - val).max()))
    # lines: their mesh vertices within 1 px of the fitted output line
    line_dev = 0.0
    for edges in res.line_edges:
        if len(edges) == 0:
            continue
        ids = np.unique(np.asarray(edges).ravel())
        P = Vu[ids]
        c = P.mean(0)
        _, _, vt = np.linalg.svd(P - c)
        n = vt[1]
        line_dev = max(line_dev, float(np.abs((P - c) @ n).max()))
    # object triangles: the affine map's x and y scales
    aniso = 0.0
    obj = np.flatnonzero(res.object_of >= 0)
    if len(obj):
        p0, p1, p2 = (Vs[T[obj, k]] for k in range(3))
        q0, q1, q2 = (Vu[T[obj, k]] for k in range(3))
        P = np.stack([p1 - p0, p2 - p0], -1)
        Q = np.stack([q1 - q0, q2 - q0], -1)
        J = Q @ np.linalg.inv(P)
        s_x = np.hypot(J[:, 0, 0], J[:, 1, 0])
        s_y = np.hypot(J[:, 0, 1], J[:, 1, 1])
        aniso = float(np.abs(s_x / s_y - 1).max())
    # travel toward the nearest power point, as fractions of the frame
    ratios, ratios_in = [], []
    pp_s = np.array([[W_S / 3, H_S / 3], [2 * W_S / 3, H_S / 3], [W_S / 3, 2 * H_S / 3], [2 * W_S / 3, 2 * H_S / 3]])
    pp_u = pp_s * [W_U / W_S, H_U / H_S]
    for o in el_s.objects:
        tri, b = locate(Vs, T, np.array([o.centroid]))
        cu = (b[0][:, None] * Vu[T[tri[0]]]).sum(0)
        d0 = np.min(np.hypot(*((pp_s - o.centroid) / [W_S, H_S]).T))
        d1 = np.min(np.hypot(*((pp_u - cu) / [W_U, H_U]).T))
        if d0 > 0.02:  # objects already on a power point tell nothing
            ratios.append(d1 / d0)
    if el_in is not None:
        Wi, Hi = el_in.width, el_in.height
        pp_i = np.array([[Wi / 3, Hi / 3], [2 * Wi / 3, Hi / 3], [Wi / 3, 2 * Hi / 3], [2 * Wi / 3, 2 * Hi / 3]])
        for o_in, o in zip(el_in.objects, el_s.objects):
            tri, b = locate(Vs, T, np.array([o.centroid]))
            cu = (b[0][:, None] * Vu[T[tri[0]]]).sum(0)
            d_in = np.min(np.hypot(*((pp_i - o_in.centroid) / [Wi, Hi]).T))
            d1 = np.min(np.hypot(*((pp_u - cu) / [W_U, H_U]).T))
            if d_in > 0.02:
                ratios_in.append(d1 / d_in)
    return dict(foldovers=fold, boundary_off=off, line_dev=line_dev, aniso=aniso, ratios=ratios, ratios_in=ratios_in,
                size_ok=(W_U, H_U) == tuple(res.size_wh), repairs=list(res.repairs))


def cases(n_scenes: int, seed: int = 2376609660):
    rng = np.random.RandomState(seed)
    from engine.detect import ElementDetector

    det = ElementDetector()
    for _ in range(n_scenes):
        frame, _ = make_scene(rng)
        yield "scene", frame, det.detect(frame).elements
    from adapters.files import read_elements

    for f in sorted((REPO / "sample_frames").glob("*.json")):
        yield f.stem, cv2.imread(str(f.with_suffix(".png"))), read_elements(f)


def evaluate(n_scenes: int, scales=(0.8, 1.0, 1.2)):
    crop = CropSolver()
    warp = WarpSolver()
    rows = []
    for name, frame, el in cases(n_scenes):
        res = crop.update(el)
        crop.reset()
        W, H = int(el.width), int(el.height)
        win = res.window
        x0, y0, x1, y1 = (int(round(v)) for v in win.xyxy)
        s_img = cv2.resize(frame[y0:y1, x0:x1], (W, H), interpolation=cv2.INTER_AREA)
        el_s = elements_in_window(el, win, (W, H))
        for k in scales:
            out = warp.update(el_s, (int(round(W * k)), H), gray=cv2.cvtColor(s_img, cv2.COLOR_BGR2GRAY))
            m = measure(out, el_s, el if len(el.objects) == len(el_s.objects) else None)
            m["name"], m["scale"] = name, k
            rows.append(m)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=40)
    ap.add_argument("--scales", default="0.8,1,1.2")
    a = ap.parse_args(argv)
    rows = evaluate(a.scenes, tuple(float(s) for s in a.scales.split(",")))
    ratios = np.concatenate([r["ratios"] for r in rows if r["ratios"]]) if rows else np.zeros(0)
    print(f"{len(rows)} warps ({a.scenes} generated scenes + the sample frames, width scales {a.scales}):")
    print(f"  fold-overs in any result:           {sum(r['foldovers'] for r in rows)}")
    print(f"  worst boundary vertex off the frame: {max(r['boundary_off'] for r in rows):.2e} px")
    print(f"  worst line vertex off its line:      {max(r['line_dev'] for r in rows):.3f} px")
    print(f"  worst object triangle |sx/sy - 1|:   {max(r['aniso'] for r in rows):.2%}")
    print(f"  output size exact:                   {all(r['size_ok'] for r in rows)}")
    print(f"  distance to the power point, output over I_S: median {np.median(ratios):.1%} "
          f"(quartiles {np.quantile(ratios, 0.25):.1%}, {np.quantile(ratios, 0.75):.1%}; {len(ratios)} objects)")
    rin = np.concatenate([r["ratios_in"] for r in rows if r["ratios_in"]])
    print(f"  ... over the distance in the input frame (crop + warp): median {np.median(rin):.1%} "
          f"(quartiles {np.quantile(rin, 0.25):.1%}, {np.quantile(rin, 0.75):.1%}; {len(rin)} objects)")
    rep = [r for r in rows if r["repairs"]]
    print(f"  results that needed a repair:        {len(rep)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
