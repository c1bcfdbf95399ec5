"""Regenerate the generated sample scenes (pictures and their elements files).

    python sample_frames/make_synthetic.py

Each scene is drawn from known shapes, so its elements file is the ground truth.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent


def seascape():
    """A sailboat and the sun over a sea, horizon at y = 262: an off-balance frame."""
    W, H, horizon = 800, 450, 262
    rng = np.random.RandomState(2376609660)
    img = np.zeros((H, W, 3), np.uint8)
    t = np.linspace(0, 1, horizon)[:, None]
    img[:horizon] = (np.array([235, 190, 120]) * (1 - t) + np.array([250, 225, 190]) * t)[:, None, :]
    s = np.linspace(0, 1, H - horizon)[:, None]
    img[horizon:] = (np.array([150, 105, 40]) * (1 - s) + np.array([90, 60, 20]) * s)[:, None, :]
    img = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    sun_c, sun_r = (640, 95), 32
    cv2.circle(img, sun_c, sun_r, (90, 215, 255), -1, cv2.LINE_AA)
    hull = np.array([[110, 268], [250, 268], [228, 296], [134, 296]], np.int32)
    sail = np.array([[182, 262], [182, 150], [240, 262]], np.int32)
    cv2.fillPoly(img, [hull], (40, 40, 190), cv2.LINE_AA)
    cv2.fillPoly(img, [sail], (245, 245, 245), cv2.LINE_AA)
    cv2.line(img, (180, 262), (180, 140), (30, 30, 30), 3, cv2.LINE_AA)
    boat = [[110, 268], [134, 296], [228, 296], [250, 268], [240, 262], [182, 140], [178, 140]]
    theta = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    sun = [[sun_c[0] + sun_r * np.cos(a), sun_c[1] + sun_r * np.sin(a)] for a in theta]
    elements = {
        "width": W, "height": H, "min_scale": 0.5,
        "objects": [{"polygon": boat, "saliency": 1.0}, {"polygon": [[round(x, 2), round(y, 2)] for x, y in sun],
                                                           "saliency": 0.6}],
        "lines": [{"p0": [0, horizon], "p1": [W, horizon], "saliency": 0.8}],
    }
    return "synthetic_seascape", img, elements


def diagonal_road():
    """A road running corner to corner and a lone tree: a diagonal and a small subject."""
    W, H = 640, 480
    rng = np.random.RandomState(7)
    img = np.full((H, W, 3), (70, 150, 90), np.uint8)
    img = np.clip(img + rng.normal(0, 6, img.shape), 0, 255).astype(np.uint8)
    cv2.line(img, (40, 60), (600, 440), (80, 80, 80), 28, cv2.LINE_AA)
    cv2.line(img, (40, 60), (600, 440), (220, 220, 220), 2, cv2.LINE_AA)
    cv2.rectangle(img, (452, 150), (462, 190), (30, 60, 90), -1)
    cv2.circle(img, (457, 130), 26, (30, 100, 40), -1, cv2.LINE_AA)
    elements = {
        "width": W, "height": H,
        "objects": [{"bbox": [431, 104, 483, 190], "saliency": 0.9}],
        "lines": [{"p0": [40, 60], "p1": [600, 440], "saliency": 0.7}],
    }
    return "synthetic_road", img, elements


if __name__ == "__main__":
    for name, img, el in (seascape(), diagonal_road()):
        cv2.imwrite(str(HERE / f"{name}.png"), img)
        (HERE / f"{name}.json").write_text(json.dumps(el, indent=1) + "\n")
        print("wrote", name)
