"""How much a warp distorts: each triangle's affine map M_S → M_U, less the global scale.

For a triangle with edges P (in M_S) and Q (in M_U) the map is J = Q·P⁻¹. The global
retarget scale diag(s^x, s^y) = diag(W_U / W_S, H_U / H_S) is not a distortion (the
crop alone applies it everywhere), so it is removed: J' = diag(1/s^x, 1/s^y)·J. Its
singular values s1 ≥ s2 say how the triangle is stretched: s1/s2 is its anisotropy
(1 for a similarity), and s1, s2 its scales against the frame's.

Writing J' = [[p, −q], [q, p]] + [[e, f], [f, −e]] (a similarity plus an
anti-similarity), s1 = √(p²+q²) + √(e²+f²) and s2 = |√(p²+q²) − √(e²+f²)|; the
bounded warp (:mod:`engine.warp`) keeps (p, q, e, f) inside linear bounds that imply
the limits on s1/s2 and on the scales.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import triangle_areas

__all__ = ["Distortion", "distortion", "flipped", "triangle_jacobians", "singular_values"]

#: A triangle is "stretched" when its anisotropy s1/s2 passes this.
STRETCH = 1.2


def triangle_jacobians(source: np.ndarray, target: np.ndarray, triangles: np.ndarray,
                       scale_xy: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """J' = diag(1/s^x, 1/s^y) · Q · P⁻¹ of every triangle, shape (T, 2, 2).

    A degenerate source triangle gets NaN entries (its map means nothing).
    """
    S = np.asarray(source, np.float64)
    U = np.asarray(target, np.float64) / np.asarray(scale_xy, np.float64)
    T = np.asarray(triangles, np.int64)
    P = np.stack([S[T[:, 1]] - S[T[:, 0]], S[T[:, 2]] - S[T[:, 0]]], -1)
    Q = np.stack([U[T[:, 1]] - U[T[:, 0]], U[T[:, 2]] - U[T[:, 0]]], -1)
    det = P[:, 0, 0] * P[:, 1, 1] - P[:, 0, 1] * P[:, 1, 0]
    ok = np.abs(det) > 1e-12 * (P ** 2).sum((1, 2))
    inv = np.full_like(P, np.nan)
    d = np.where(ok, det, 1.0)
    inv[:, 0, 0], inv[:, 1, 1] = P[:, 1, 1] / d, P[:, 0, 0] / d
    inv[:, 0, 1], inv[:, 1, 0] = -P[:, 0, 1] / d, -P[:, 1, 0] / d
    inv[~ok] = np.nan
    return Q @ inv


def singular_values(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s1, s2) of 2×2 maps, s1 ≥ s2 ≥ 0, from the similarity/anti-similarity split."""
    p, q = (J[:, 0, 0] + J[:, 1, 1]) / 2, (J[:, 1, 0] - J[:, 0, 1]) / 2
    e, f = (J[:, 0, 0] - J[:, 1, 1]) / 2, (J[:, 1, 0] + J[:, 0, 1]) / 2
    sim, anti = np.hypot(p, q), np.hypot(e, f)
    return sim + anti, np.abs(sim - anti)


@dataclass(frozen=True)
class Distortion:
    """The distortion of one warp.

    Attributes
    ----------
    max_anisotropy : float
        The largest s1/s2 over the triangles (inf for a flattened one).
    stretched_share : float
        The share of the picture's area (in M_S) whose triangles have s1/s2 > 1.2.
    min_scale, max_scale : float
        The smallest s2 and the largest s1, against the global scale.
    foldovers : int
        Triangles whose orientation flips (det J' ≤ 0).
    """

    max_anisotropy: float
    stretched_share: float
    min_scale: float
    max_scale: float
    foldovers: int

    def to_dict(self) -> dict:
        return {"max_anisotropy": _finite(self.max_anisotropy), "stretched_share": self.stretched_share,
                "min_scale": self.min_scale, "max_scale": _finite(self.max_scale), "foldovers": self.foldovers}


def _finite(v: float) -> float | None:
    """JSON has no infinity: a flattened triangle's anisotropy is reported as null."""
    return float(v) if np.isfinite(v) else None


def distortion(source: np.ndarray, target: np.ndarray, triangles: np.ndarray,
               scale_xy: tuple[float, float] = (1.0, 1.0)) -> Distortion:
    """Measure a warp M_S → M_U (see the module notes).

    Examples
    --------
    >>> import numpy as np
    >>> S = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    >>> T = np.array([[0, 1, 2], [0, 2, 3]])
    >>> d = distortion(S, S * [2.0, 1.0], T)          # stretched 2x along x
    >>> round(d.max_anisotropy, 3), d.stretched_share
    (2.0, 1.0)
    >>> distortion(S, S * [2.0, 1.0], T, (2.0, 1.0)).max_anisotropy   # ... by the retarget scale
    1.0
    """
    T = np.asarray(triangles, np.int64)
    if len(T) == 0:
        return Distortion(1.0, 0.0, 1.0, 1.0, 0)
    J = triangle_jacobians(source, target, T, scale_xy)
    S = np.asarray(source, np.float64)
    e1, e2 = S[T[:, 1]] - S[T[:, 0]], S[T[:, 2]] - S[T[:, 0]]
    area = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) / 2
    good = np.isfinite(J).all((1, 2))
    J, area = J[good], area[good]
    s1, s2 = singular_values(J)
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        aniso = np.where(s2 > 0, s1 / np.where(s2 > 0, s2, 1.0), np.inf)
    total = area.sum()
    share = float(area[aniso > STRETCH].sum() / total) if total > 0 else 0.0
    if not len(J):
        return Distortion(1.0, 0.0, 1.0, 1.0, 0)
    return Distortion(float(aniso.max()), share, float(s2.min()), float(s1.max()),
                      int(np.count_nonzero(det <= 0)))


def flipped(source: np.ndarray, target: np.ndarray, triangles: np.ndarray) -> bool:
    """Whether any triangle is flattened or turned over between two meshes.

    Stricter than :attr:`Distortion.foldovers`, which skips triangles already
    degenerate in ``source``: here a triangle of zero area in either mesh counts.

    Parameters
    ----------
    source, target : ndarray of shape (V, 2)
        The same vertices in the two meshes (e.g. M_S and M_U).
    triangles : ndarray of shape (T, 3), int

    Examples
    --------
    >>> S = np.array([[0, 0], [10, 0], [0, 10]], float)
    >>> T = np.array([[0, 1, 2]])
    >>> flipped(S, S * 2.0, T), flipped(S, S * [-1.0, 1.0], T), flipped(S, S * [1.0, 0.0], T)
    (False, True, True)
    """
    T = np.asarray(triangles, np.int64)
    before = triangle_areas(np.asarray(source, np.float64), T)
    after = triangle_areas(np.asarray(target, np.float64), T)
    return bool(np.any(before * after <= 0))
