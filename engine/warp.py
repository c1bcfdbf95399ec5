"""The optimal aesthetic warp (paper §6): one sparse solve over a triangle mesh.

Unknowns are the vertex positions of M_U and each triangle's scales (s_t^x, s_t^y).
The energy (eq. 11) is E_co (eq. 8) + λ·E_sc (eq. 9) + μ·E_sm (eq. 10); feature lines
stay straight (eq. 12) and conflicting elements keep their relative positions (eq. 14)
as heavily weighted soft constraints; the boundary positions, the boundary triangles'
scales and the object triangles' scales G_t = β·I (eq. 13) are hard constraints. The
hard constraints only fix variables, so they are eliminated and what remains is one
sparse symmetric positive definite system, factorised once (and kept, for a stream).

Normalisation of the weights
----------------------------
The paper's weights (ω = 0.1/0.1/0.03, λ = 1, μ = 0.5) mix squared pixels with
area-weighted Jacobian errors, so their balance depends on the picture size. Here

- distances of the composition term are divided by D = max(W_U, H_U): E_co is a
  fraction of the frame squared, whatever the resolution;
- the triangle weight σ̄(t) is its saliency times its share of the frame's area
  (Σ_t σ̄(t) ≤ 1), so E_sc and E_sm are area-averaged, dimensionless Jacobian errors;
- E_co is multiplied by ``gain`` (default 60). Moving an element by a fraction δ of
  the frame bends the background's Jacobians by about δ/0.3 over half the frame, an
  E_sc of about 5·δ²; with ω_ob = 0.1 the composition term pays 0.1·δ² per unit of
  gain, so a gain of 60 lets an element travel ~85 % of the way before the
  deformation costs as much as what is left. The acceptance figures in the tests
  (median remaining distance ≤ 40 %) are measured at this default;
- the soft constraints (12) and (14) weigh ``hard_weight`` (default 100) times the
  gain, on residuals also divided by D;
- ω_vb is 0.01 in the warp, a third of the paper's 0.03 (which the crop keeps). For one
  object the composition term's optimum lies at ω_vb / (ω_ob + ω_vb) of the way from its
  power point to the frame centre: 23 % with 0.03, which is about where the optimal crop
  already put it, so the warp would hardly move anything. With 0.01 (9 %) elements
  travel: on generated scenes and the sample frames the median distance to the nearest
  power point falls from ~50 % to ~37 % of the input frame's (``tools/eval_warp.py``).

Fold-overs
----------
After every solve the output triangles' signed areas are checked. If any triangle is
inverted or degenerate the solve is repaired and repeated: stiffer deformation (λ and
μ × 4), then a shorter step toward the targets (gain ÷ 2), then (when the output is
squeezed) the adaptive simplification of §6.4; as a last resort the uniform scaling
of the frame, which can never fold, is returned. Only a valid mesh leaves this module,
and ``WarpResult.repairs`` says what was done.

Numerical failures
------------------
A frame whose numbers fail (a degenerate triangle, a singular or failed factorisation,
a non-finite solution) does not raise: :meth:`WarpSolver.update` forgets its kept state
and returns a result with ``ok=False`` and the ``reason``, whose mesh is the frame's two
triangles scaled uniformly (the crop alone). The next frame starts afresh.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .distortion import Distortion, distortion
from .elements import Elements, FeatureLine, LineKind, SalientObject
from .mesh import Mesh, MeshConfig, build_mesh, locate, mesh_edges, triangle_areas
from .types import CropWindow

__all__ = ["NUMERICAL_ERRORS", "WarpConfig", "WarpError", "WarpResult", "WarpSolver", "elements_in_window",
           "warp_elements"]


class WarpError(ArithmeticError):
    """The warp's numbers failed on this frame: a degenerate triangle, a singular or
    failed factorisation, a non-finite solution."""


#: What a numerical failure of the mesh, the solve or the render can raise. Callers
#: that fall back to the crop alone catch exactly these (never a bare Exception):
#: ArithmeticError covers MeshError, WarpError, FloatingPointError (under
#: ``np.errstate(all='raise')``) and ZeroDivisionError; MatrixRankWarning is raised when
#: warnings are errors.
NUMERICAL_ERRORS = (ArithmeticError, np.linalg.LinAlgError, spla.MatrixRankWarning)

_PEAKS = (0.1, 0.56, 0.82)


@dataclass(frozen=True)
class WarpConfig:
    """Parameters of the warp operator (see the module notes on normalisation).

    Parameters
    ----------
    edge_length : float or None
        Average mesh edge length in I_S pixels (15–35 in the paper). None picks the
        length that gives about ``target_vertices`` vertices (28 px at 640×480), so
        the solve costs the same at any resolution.
    target_vertices : int
        The mesh size aimed at when ``edge_length`` is None.
    weights : tuple of float
        ``(ω_ob, ω_li, ω_vb)`` of eq. 8. The balance weight is a third of the paper's
        0.03 (see the module notes): the crop has already traded balance against the
        thirds with the paper's weights, and with 0.03 again the warp would hold a lone
        object a quarter of the way back toward the centre, where the crop left it.
    lam, mu : float
        λ and μ of eq. 11. μ is 5 rather than the paper's 0.5: under this module's
        normalisation (area-share weights) a stiffer smoothness spreads the deformation
        over more triangles, which folds less often and lets elements travel as far
        (``tools/eval_warp.py``: 62 instead of 70 repaired warps of 138, median distance
        35.5 % instead of 36.0 %).
    gain : float
        Multiplier of the (normalised) composition term.
    hard_weight : float
        Weight of the soft constraints (12) and (14), relative to the gain.
    background_saliency : float
        Saliency of triangles outside every object when no saliency map is given.
    simplify : bool or None
        Adaptive mesh simplification (§6.4); None turns it on when the output is
        squeezed in either direction.
    simplify_threshold : float
        Edges of M_U shorter than this fraction of ``edge_length`` are collapsed.
    min_area_ratio : float
        An output triangle whose area falls under this fraction of its uniformly
        scaled area counts as degenerate.
    object_stiffness : float
        Weight of the scaling term (9) inside objects relative to the background, so
        that object triangles really follow G_t = β·I and keep their shape.
    line_stiffness : float
        Extra weight of the straightness rows (12) over the other soft constraints.
    mesh_reuse : float
        In a stream (``update(..., warm=True)``): the mesh and the factorisation are
        kept while no element moved more than this fraction of I_S's width.
    rigid_objects : bool
        Objects move as similarities v = β·p + τ (their triangles' J_t = G_t = β·I
        exactly); False keeps J_t ≈ G_t soft, as in the paper, weighted by
        ``object_stiffness``.
    """

    edge_length: float | None = None
    target_vertices: int = 450
    weights: tuple[float, float, float] = (0.1, 0.1, 0.01)
    lam: float = 1.0
    mu: float = 5.0
    gain: float = 60.0
    hard_weight: float = 100.0
    background_saliency: float = 0.1
    simplify: bool | None = None
    simplify_threshold: float = 0.4
    min_area_ratio: float = 0.02
    object_stiffness: float = 2000.0
    mesh_reuse: float = 0.03
    line_stiffness: float = 40.0
    rigid_objects: bool = True
    canny: bool = True

    def __post_init__(self) -> None:
        for name in ("lam", "mu", "gain", "hard_weight"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive, got {v}")
        if not 0.0 <= self.background_saliency <= 1.0:
            raise ValueError(f"background_saliency must lie in [0, 1], got {self.background_saliency}")
        if not 0.0 < self.simplify_threshold < 1.0:
            raise ValueError(f"simplify_threshold must lie in (0, 1), got {self.simplify_threshold}")
        if self.edge_length is not None:
            MeshConfig(edge_length=self.edge_length)  # validates it
        if not 16 <= self.target_vertices <= 100_000:
            raise ValueError(f"target_vertices must lie in [16, 100000], got {self.target_vertices}")

    def edge_for(self, width: float, height: float) -> float:
        """The mesh edge length for an I_S of this size."""
        if self.edge_length is not None:
            return float(self.edge_length)
        # a regular triangle mesh has one vertex per (√3/2)·L² of area
        L = math.sqrt(width * height / (0.866 * self.target_vertices))
        return float(min(max(L, 6.0), 120.0))


@dataclass(frozen=True, eq=False)
class WarpResult:
    """The warped mesh: M_S in I_S pixels, M_U in output pixels, same triangles."""

    source_size_wh: tuple[int, int]
    size_wh: tuple[int, int]
    source_vertices: np.ndarray
    target_vertices: np.ndarray
    triangles: np.ndarray
    energy_before: float
    energy: float
    foldovers: int
    repairs: tuple[str, ...]
    beta: float
    object_of: np.ndarray
    line_edges: list
    stats: dict = field(default_factory=dict)
    ok: bool = True
    reason: str | None = None
    #: Why the output is the crop alone (the uniform scaling of I_S), or None when warped.
    fallback: str | None = None

    @property
    def distortion(self) -> Distortion:
        """The warp's distortion, measured from its mesh (see :mod:`engine.distortion`)."""
        d = self.__dict__.get("_distortion")
        if d is None:
            sx, sy = self.size_wh[0] / self.source_size_wh[0], self.size_wh[1] / self.source_size_wh[1]
            d = distortion(self.source_vertices, self.target_vertices, self.triangles, (sx, sy))
            object.__setattr__(self, "_distortion", d)
        return d

    def mesh_dict(self) -> dict:
        return {"source_vertices": self.source_vertices.tolist(), "target_vertices": self.target_vertices.tolist(),
                "triangles": self.triangles.tolist()}

    def to_dict(self, *, with_mesh: bool = True) -> dict:
        out = {"width": self.size_wh[0], "height": self.size_wh[1], "energy_before": self.energy_before,
               "energy": self.energy, "foldovers": self.foldovers, "repairs": list(self.repairs),
               "beta": self.beta, "vertices": len(self.source_vertices), "triangles": len(self.triangles)}
        d = self.distortion
        out.update(max_anisotropy=d.to_dict()["max_anisotropy"], stretched_share=d.stretched_share,
                   min_scale=d.min_scale, max_scale=d.to_dict()["max_scale"], fallback=self.fallback)
        if not self.ok:
            out["ok"], out["reason"] = False, self.reason
        if with_mesh:
            out["mesh"] = self.mesh_dict()
        return out


# ----------------------------------------------------------------------------------
# Elements in I_S
# ----------------------------------------------------------------------------------
def elements_in_window(elements: Elements, window: CropWindow, size_wh: tuple[int, int]) -> Elements:
    """The elements of the input frame, in the pixels of I_S (the window resampled).

    Objects are clipped to the window; lines are clipped too, and dropped if nothing
    (or under 2 px) of them is left.
    """
    W, H = size_wh
    kx, ky = W / window.w, H / window.h

    def tx(p):
        p = np.asarray(p, dtype=np.float64)
        return np.stack([(p[..., 0] - window.x) * kx, (p[..., 1] - window.y) * ky], -1)

    objects = []
    for o in elements.objects:
        if o.polygon is not None:
            poly = np.clip(tx(o.polygon), 0, [W, H])
        else:
            x0, y0, x1, y1 = o.bbox
            poly = np.clip(tx(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])), 0, [W, H])
        try:
            objects.append(SalientObject.from_polygon(poly, o.saliency, extra=dict(o.extra)))
        except ValueError:
            continue
    lines = []
    for ln in elements.lines:
        a, b = tx(ln.p0), tx(ln.p1)
        from .mesh import clip_segment

        c = clip_segment(a, b, W, H)
        if c is None or np.hypot(*(c[1] - c[0])) < 2.0:
            continue
        lines.append(FeatureLine.from_points(c[0], c[1], ln.saliency, extra=dict(ln.extra)))
    return Elements(W, H, objects=tuple(objects), lines=tuple(lines))


# ----------------------------------------------------------------------------------
# The linear system
# ----------------------------------------------------------------------------------
class _Rows:
    """Weighted residual rows r = a·z − c, assembled as a sparse least-squares system."""

    def __init__(self, n_vars: int) -> None:
        self.n = n_vars
        self.r, self.c, self.v = [], [], []
        self.rhs, self.w = [], []
        self.count = 0

    def add(self, cols, vals, target, weight) -> None:
        """Add rows: cols/vals of shape (R, K), target and weight of shape (R,)."""
        cols = np.asarray(cols, dtype=np.int64)
        vals = np.asarray(vals, dtype=np.float64)
        R = cols.shape[0]
        if R == 0:
            return
        rows = self.count + np.repeat(np.arange(R), cols.shape[1])
        self.r.append(rows)
        self.c.append(cols.ravel())
        self.v.append(vals.ravel())
        self.rhs.append(np.broadcast_to(np.asarray(target, dtype=np.float64), (R,)))
        self.w.append(np.broadcast_to(np.asarray(weight, dtype=np.float64), (R,)))
        self.count += R

    def matrix(self):
        A = sp.csr_matrix((np.concatenate(self.v), (np.concatenate(self.r), np.concatenate(self.c))),
                          shape=(self.count, self.n))
        return A, np.concatenate(self.rhs), np.concatenate(self.w)


@dataclass
class _Problem:
    """What one solve needs; the matrix parts are kept for reuse."""

    mesh: Mesh
    n_vars: int
    fixed: np.ndarray  # bool (n_vars,)
    fixed_values: np.ndarray  # (n_vars,)
    A: sp.csr_matrix
    c: np.ndarray
    w: np.ndarray
    groups: dict  # name -> slice of rows, for the energy split
    map_T: sp.csc_matrix | None = None  # z = map_T @ u + map_z0: the unknowns u that remain
    map_z0: np.ndarray | None = None


def _rigid_map(mesh: Mesh, fixed: np.ndarray, values: np.ndarray, beta: float, rigid: bool):
    """The change of variables that removes the hard constraints.

    Fixed variables take their values. With ``rigid``, every vertex of an object's
    triangles follows that object's similarity ``v = β·p + τ_o`` (eq. 13 taken at its
    word: G_t = β·I and J_t = G_t), so the object keeps its shape exactly and only its
    translation τ_o stays unknown; a frame side the object touches fixes τ along that
    axis, and an object touching two opposite sides is left deformable along that axis.
    """
    N, n_vars = mesh.n_vertices, len(fixed)
    owner = np.full(N, -1)
    if rigid and mesh.object_of.size:
        counts = np.bincount(mesh.object_of[mesh.object_of >= 0], minlength=1)
        for o in np.argsort(-counts):
            if counts[o] == 0:
                continue
            vids = np.unique(mesh.triangles[mesh.object_of == o])
            vids = vids[owner[vids] < 0]
            owner[vids] = o
    cols = np.full(n_vars, -1)  # which unknown each variable follows (or -1)
    coef = np.zeros(n_vars)
    z0 = np.where(fixed, values, 0.0)
    n_u = 0
    free = ~fixed
    for o in np.unique(owner[owner >= 0]):
        vids = np.flatnonzero(owner == o)
        for axis in (0, 1):
            var = axis * N + vids
            p = mesh.vertices[vids, axis]
            pinned = fixed[var]
            taus = values[var[pinned]] - beta * p[pinned]
            if pinned.any() and np.ptp(taus) > 1e-6 * max(mesh.width, mesh.height):
                continue  # touches both sides along this axis: stays deformable
            free[var] = False
            if pinned.any():
                z0[var] = beta * p + taus.mean()
            else:
                z0[var] = beta * p
                cols[var] = n_u
                coef[var] = 1.0
                n_u += 1
    idx = np.flatnonzero(free)
    cols[idx] = n_u + np.arange(len(idx))
    coef[idx] = 1.0
    n_u += len(idx)
    rows = np.flatnonzero(cols >= 0)
    T = sp.csc_matrix((coef[rows], (rows, cols[rows])), shape=(n_vars, n_u))
    return T, z0


def _tri_inverse_edges(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Per triangle, the inverse of [p1 − p0, p2 − p0] (2 × 2).

    Raises WarpError on a degenerate triangle (twice its area under 1e-12 of its
    squared edges), whose inverse would be singular or meaningless.
    """
    p0, p1, p2 = (V[T[:, k]] for k in range(3))
    e1, e2 = p1 - p0, p2 - p0
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    size = (e1 ** 2).sum(1) + (e2 ** 2).sum(1)
    bad = ~(np.abs(det) > 1e-12 * size)
    if bad.any():
        t = int(np.flatnonzero(bad)[0])
        raise WarpError(f"M_S has a degenerate triangle ({int(bad.sum())} of {len(T)}; area {det[t] / 2:.3g} px^2)")
    E = np.stack([e1, e2], axis=-1)  # (T, 2, 2), columns are edges
    return np.linalg.inv(E)


def _nearest_third(v: float, extent: float) -> float:
    return 1.0 / 3.0 if v < extent / 2.0 else 2.0 / 3.0


def _element_anchor(mesh: Mesh, points: np.ndarray):
    tri, bary = locate(mesh.vertices, mesh.triangles, points)
    return mesh.triangles[tri], bary  # (P, 3) vertex ids and weights


class WarpSolver:
    """The warp operator of §6, kept across frames.

    ``update`` builds M_S (or keeps it while the frame's elements have not moved),
    assembles and factorises the system, solves, and repairs any fold-over.

    Examples
    --------
    >>> from engine.elements import Elements, SalientObject
    >>> el = Elements(320, 240, objects=(SalientObject.from_bbox((140, 100, 180, 140)),))
    >>> res = WarpSolver().update(el, (320, 240))
    >>> res.foldovers, res.target_vertices.shape == res.source_vertices.shape
    (0, True)
    """

    def __init__(self, config: WarpConfig | None = None) -> None:
        self.config = config or WarpConfig()
        self._factor = None
        self._state = None  # (M_S, output size, element signature, (K, factor, solution)) for warm frames
        self._beta_last = 1.0
        self.stats: dict = {}

    def reset(self) -> None:
        """Forget the kept mesh and factorisation."""
        self._factor = None
        self._state = None

    # -- public --------------------------------------------------------------------
    def update(self, elements_s: Elements, out_size_wh: tuple[int, int], *, gray: np.ndarray | None = None,
               saliency: np.ndarray | None = None, mesh: Mesh | None = None, warm: bool = False) -> WarpResult:
        """Warp I_S (whose elements are ``elements_s``) to an output of ``out_size_wh``.

        Parameters
        ----------
        elements_s : Elements
            The elements in I_S pixels (see :func:`elements_in_window`).
        out_size_wh : tuple of int
            (W_U, H_U); s^x = W_U / W_S and s^y = H_U / H_S.
        gray : ndarray of shape (H_S, W_S), uint8, optional
            I_S in grey, for Canny points of the mesh.
        saliency : ndarray of shape (h, w), float, optional
            A saliency map of I_S for the triangle weights σ(t).
        mesh : Mesh, optional
            A mesh M_S to use instead of building one.
        warm : bool
            A frame of a stream: keep the last M_S and factorisation while the elements
            barely moved (see ``mesh_reuse``); ``stats['warm']`` says whether it did.

        Returns
        -------
        result : WarpResult
            ``ok=False`` with the ``reason`` when the frame's numbers failed (see
            ``NUMERICAL_ERRORS``): the mesh is then I_S's two triangles scaled uniformly,
            and the kept state is forgotten.
        """
        W_U, H_U = (int(v) for v in out_size_wh)
        if W_U < 1 or H_U < 1:
            raise ValueError(f"out_size_wh must be positive, got {out_size_wh}")
        try:
            return self._update(elements_s, (W_U, H_U), gray, saliency, mesh, warm)
        except NUMERICAL_ERRORS as e:
            # one bad frame: forget the kept mesh and factor, give the crop alone
            self.reset()
            return self._failed(elements_s, (W_U, H_U), e)

    def _failed(self, el: Elements, size_u: tuple[int, int], err: BaseException) -> WarpResult:
        """The result of a frame whose numbers failed: I_S's two triangles, scaled uniformly."""
        W_S, H_S = float(el.width), float(el.height)
        W_U, H_U = size_u
        why = (str(err).strip().splitlines() or [""])[0][:200]
        reason = f"the warp failed on this frame ({type(err).__name__}: {why}); the crop is shown alone"
        self.stats = {"warm": False, "failed": reason}
        return WarpResult((int(round(W_S)), int(round(H_S))), (W_U, H_U),
                          np.array([[0.0, 0.0], [W_S, 0.0], [W_S, H_S], [0.0, H_S]]),
                          np.array([[0.0, 0.0], [W_U, 0.0], [W_U, H_U], [0.0, H_U]], dtype=np.float64),
                          np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32), math.nan, math.nan, 0, (),
                          math.sqrt(W_U / W_S * H_U / H_S), np.full(2, -1, dtype=np.int64),
                          [np.zeros((0, 2), dtype=np.int64) for _ in el.lines], dict(self.stats), ok=False,
                          reason=reason, fallback=reason)

    def _update(self, elements_s: Elements, out_wh: tuple[int, int], gray, saliency, mesh, warm) -> WarpResult:
        cfg = self.config
        W_U, H_U = out_wh
        t0 = time.perf_counter()
        if warm and mesh is None:
            try:
                got = self._warm_update(elements_s, (W_U, H_U), saliency, t0)
            except NUMERICAL_ERRORS:
                got = None  # the kept mesh or factor went bad: build everything anew
                self.reset()
            if got is not None:
                return got
        if mesh is None:
            edge = cfg.edge_for(elements_s.width, elements_s.height)
            mesh = build_mesh(elements_s, gray=gray, config=MeshConfig(edge_length=edge, canny=cfg.canny))
        t_mesh = time.perf_counter()
        W_S, H_S = mesh.width, mesh.height
        sx, sy = W_U / W_S, H_U / H_S
        uniform = mesh.vertices * [sx, sy]
        simplify = cfg.simplify if cfg.simplify is not None else (sx < 0.999 or sy < 0.999)

        repairs: list[str] = []
        stats: dict = {}
        prob, beta = self._assemble(mesh, elements_s, (W_U, H_U), saliency, cfg.lam, cfg.mu, cfg.gain)
        V_U, solve_stats = self._solve(prob)
        stats.update(solve_stats)
        if simplify:
            m2 = self._simplify(mesh, V_U, cfg.simplify_threshold * cfg.edge_for(mesh.width, mesh.height))
            if m2 is not None:
                repairs.append(f"simplified the mesh ({mesh.n_vertices} -> {m2.n_vertices} vertices, §6.4)")
                mesh = m2
                uniform = mesh.vertices * [sx, sy]
                prob, beta = self._assemble(mesh, elements_s, (W_U, H_U), saliency, cfg.lam, cfg.mu, cfg.gain)
                V_U, solve_stats = self._solve(prob)
                stats.update(solve_stats)
        z_best = self._last_z
        keep = (self._factor, 1.0, None, None)  # for a warm frame: factor, stiffness, local stiffness, step
        if self._foldovers(mesh, V_U, sx, sy):
            # Repairs. The base is the warp with (almost) no composition push: the pure
            # retargeting, objects isotropic, which does not fold in practice (else the
            # uniform scaling, which never does). From it, the longest fold-free step
            # toward this solution, or a stiffer solve (or the longest step toward that);
            # the option that leaves the composition energy lowest wins.
            for stiff, shrink in ((1.0, 1.0), (16.0, 1.0), (16.0, 0.9), (16.0, 0.75)):
                p0, _ = self._assemble(mesh, elements_s, (W_U, H_U), saliency, cfg.lam * stiff, cfg.mu * stiff,
                                       cfg.gain * 1e-4, beta_scale=shrink)
                V0, _ = self._solve(p0)
                z0 = self._last_z
                if not self._foldovers(mesh, V0, sx, sy):
                    base = [self._factor, stiff, shrink]
                    break
            else:
                V0, z0 = uniform, self._blend_z(prob, uniform, z_best, 0.0, sx, sy)
                base = ["uniform"]
            full_factor = keep[0]
            options = []
            # stiffen just where it folds (and around), a few rounds
            stiff_t = np.ones(len(mesh.triangles))
            V_loc = V_U
            for _ in range(4):
                bad = self._folded(mesh, V_loc, sx, sy)
                if not bad.any():
                    break
                near = np.isin(mesh.triangles, np.unique(mesh.triangles[bad])).any(1)
                stiff_t[near] *= 10.0
                p3, _ = self._assemble(mesh, elements_s, (W_U, H_U), saliency, cfg.lam, cfg.mu, cfg.gain,
                                       tri_stiff=stiff_t)
                V_loc, _ = self._solve(p3)
            z_loc = self._last_z
            if not self._foldovers(mesh, V_loc, sx, sy):
                options.append(("stiffer deformation where the mesh folded", V_loc, z_loc,
                                (self._factor, 1.0, stiff_t.copy(), None)))
            t = self._max_step(mesh, V0, V_U, sx, sy)
            options.append((f"shorter step ({t:.0%} of the way to the solution)", V0 + t * (V_U - V0),
                            z0 + t * (z_best - z0), (full_factor, 1.0, None, tuple(base) + (t,))))
            for stiff in (4.0, 16.0):
                p2, _ = self._assemble(mesh, elements_s, (W_U, H_U), saliency, cfg.lam * stiff, cfg.mu * stiff,
                                       cfg.gain)
                V2, _ = self._solve(p2)
                z2 = self._last_z
                if not self._foldovers(mesh, V2, sx, sy):
                    options.append((f"stiffer deformation (lambda, mu x{stiff:g})", V2, z2,
                                    (self._factor, stiff, None, None)))
                    break
                t2 = self._max_step(mesh, V0, V2, sx, sy)
                options.append((f"stiffer deformation (lambda, mu x{stiff:g}) and a shorter step ({t2:.0%})",
                                V0 + t2 * (V2 - V0), z0 + t2 * (z2 - z0), None))
            scores = [self._composition_energy(prob, opt[1]) for opt in options]
            label, V_U, z_best, keep = options[int(np.argmin(scores))]
            repairs.append(label)
        if self._foldovers(mesh, V_U, sx, sy):  # cannot happen: the step keeps every area positive
            repairs.append("fell back to uniform scaling")
            V_U, z_best = uniform, None
        self._last_z = z_best
        # keep M_S and the factor (with the stiffness it was solved with) for the next
        # frame, unless the result is a blend rather than a solve
        self._state = None if keep is None or z_best is None else (
            mesh, (W_U, H_U), self._signature(elements_s), keep[0], keep[1], keep[2], keep[3])
        stats["warm"] = False
        stats["mesh_ms"] = (t_mesh - t0) * 1e3
        stats["warp_ms"] = (time.perf_counter() - t_mesh) * 1e3
        self.stats = stats
        return self._result(mesh, V_U, (W_U, H_U), sx, sy, prob, beta if z_best is not None else None, uniform,
                            repairs, stats)

    def _result(self, mesh, V_U, size_u, sx, sy, prob, beta, uniform, repairs, stats) -> WarpResult:
        W_U, H_U = size_u
        energy = self._energy(prob, V_U, beta, mesh, sx, sy)
        energy_before = self._energy(prob, uniform, None, mesh, sx, sy)
        if not np.isfinite(V_U).all():
            raise WarpError("the solve gave non-finite vertex positions")
        # boundary vertices exactly on the output frame
        V_U = V_U.copy()
        b = mesh.boundary
        V_U[(b & 1) > 0, 0] = 0.0
        V_U[(b & 2) > 0, 0] = W_U
        V_U[(b & 4) > 0, 1] = 0.0
        V_U[(b & 8) > 0, 1] = H_U
        folds = self._foldovers(mesh, V_U, sx, sy)
        if folds:  # the repairs end in the uniform scaling, which cannot fold: numbers went wrong
            raise WarpError(f"{folds} output triangles fold over after every repair")
        return WarpResult((int(round(mesh.width)), int(round(mesh.height))), (W_U, H_U), mesh.vertices.copy(), V_U,
                          mesh.triangles.copy(), float(energy_before), float(energy), folds, tuple(repairs),
                          float(beta if beta is not None else self._beta_last), mesh.object_of.copy(),
                          mesh.line_edges, stats)

    # -- assembly ------------------------------------------------------------------
    def _assemble(self, mesh: Mesh, el: Elements, out_wh, saliency, lam, mu, gain, beta_scale: float = 1.0,
                  tri_stiff: np.ndarray | None = None):
        cfg = self.config
        V, T = mesh.vertices, mesh.triangles
        N, M = len(V), len(T)
        W_S, H_S = mesh.width, mesh.height
        W_U, H_U = out_wh
        sx, sy = W_U / W_S, H_U / H_S
        D = float(max(W_U, H_U))
        X, Y, SX, SY = 0, N, 2 * N, 2 * N + M
        n_vars = 2 * N + 2 * M
        rows = _Rows(n_vars)
        groups = {}

        # triangle weights σ̄(t): saliency × share of the frame's area
        area = np.abs(triangle_areas(V, T))
        share = area / (W_S * H_S)
        sal = np.full(M, cfg.background_saliency)
        if saliency is not None:
            import cv2

            smap = cv2.resize(np.asarray(saliency, np.float32), (int(round(W_S)), int(round(H_S))))
            cent = V[T].mean(1)
            ci = np.clip(cent.astype(int), 0, [smap.shape[1] - 1, smap.shape[0] - 1])
            sal = np.maximum(sal, smap[ci[:, 1], ci[:, 0]])
        for k, o in enumerate(el.objects):
            sal[mesh.object_of == k] = np.maximum(sal[mesh.object_of == k], o.saliency)
        sbar = sal * share

        # (9) scaling: ||J_t − G_t||², J_t = Q_t · P_t⁻¹ is linear in M_U
        Minv = _tri_inverse_edges(V, T)  # (M, 2, 2)
        i0, i1, i2 = T[:, 0], T[:, 1], T[:, 2]
        # object triangles hold their shape (J ≈ β·I, eq. 13): their scaling rows are stiffer
        wsc = np.sqrt(lam * sbar * np.where(mesh.object_of >= 0, cfg.object_stiffness, 1.0)
                      * (1.0 if tri_stiff is None else tri_stiff))
        start = rows.count
        for a, base, scol in ((0, X, SX), (1, Y, SY)):  # row a of J (x or y of the output)
            for bcol in (0, 1):  # column of J
                m0, m1 = Minv[:, 0, bcol], Minv[:, 1, bcol]
                cols = np.stack([base + i0, base + i1, base + i2], 1)
                vals = np.stack([-(m0 + m1), m0, m1], 1)
                if a == bcol:  # diagonal entries compare with s_t^x or s_t^y
                    cols = np.concatenate([cols, (scol + np.arange(M))[:, None]], 1)
                    vals = np.concatenate([vals, -np.ones((M, 1))], 1)
                else:
                    cols = np.concatenate([cols, cols[:, :1]], 1)
                    vals = np.concatenate([vals, np.zeros((M, 1))], 1)
                rows.add(cols, vals, 0.0, wsc)
        groups["scaling"] = slice(start, rows.count)

        # (10) smoothness between triangles sharing an edge
        e = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
        e.sort(1)
        owner = np.tile(np.arange(M), 3)
        order = np.lexsort((e[:, 1], e[:, 0]))
        e, owner = e[order], owner[order]
        same = np.all(e[1:] == e[:-1], axis=1)
        s_idx, t_idx = owner[:-1][same], owner[1:][same]
        wsm = np.sqrt(mu * (sbar[s_idx] + sbar[t_idx]) / 2.0)
        start = rows.count
        for base in (SX, SY):
            rows.add(np.stack([base + t_idx, base + s_idx], 1), np.tile([1.0, -1.0], (len(s_idx), 1)), 0.0, wsm)
        groups["smoothness"] = slice(start, rows.count)

        # (8) composition, targets fixed from I_S; element positions through M_S
        w_ob, w_li, w_vb = cfg.weights
        start = rows.count
        objs = el.objects
        obj_anchor = None
        if objs:
            cents = np.array([o.centroid for o in objs])
            obj_anchor = _element_anchor(mesh, cents)
            sig = np.array([o.saliency * o.area for o in objs])
            tot = sig.sum() if sig.sum() > 0 else 1.0
            vid, bw = obj_anchor
            for k, o in enumerate(objs):
                px = _nearest_third(o.centroid[0], W_S) * W_U
                py = _nearest_third(o.centroid[1], H_S) * H_U
                wk = math.sqrt(gain * w_ob * sig[k] / tot) / D
                rows.add([X + vid[k]], [bw[k]], px, wk)
                rows.add([Y + vid[k]], [bw[k]], py, wk)
            areas = np.array([o.area for o in objs])
            aw = areas / areas.sum()
            wvb = math.sqrt(gain * w_vb) / D
            # mass centre (eq. 3) of the objects, each through its own anchor
            cols = (vid).ravel()
            vals = (aw[:, None] * bw).ravel()
            rows.add([X + cols], [vals], W_U / 2.0, wvb)
            rows.add([Y + cols], [vals], H_U / 2.0, wvb)
        line_targets = []
        if el.lines:
            mids = np.array([ln.midpoint for ln in el.lines])
            lvid, lbw = _element_anchor(mesh, mids)
            sig = np.array([ln.weight for ln in el.lines])
            tot = sig.sum()
            diag = math.hypot(W_U, H_U)
            for k, ln in enumerate(el.lines):
                wk = math.sqrt(gain * w_li * sig[k] / tot) / D
                kind = ln.kind
                if kind is LineKind.HORIZONTAL:
                    b = _nearest_third(ln.midpoint[1], H_S)
                    rows.add([Y + lvid[k]], [lbw[k]], b * H_U, wk)
                    line_targets.append(("h", b))
                elif kind is LineKind.VERTICAL:
                    a = _nearest_third(ln.midpoint[0], W_S)
                    rows.add([X + lvid[k]], [lbw[k]], a * W_U, wk)
                    line_targets.append(("v", a))
                elif ln.slope_sign > 0:  # to the diagonal (0, 0)–(W_U, H_U): H·x − W·y = 0
                    rows.add([np.concatenate([X + lvid[k], Y + lvid[k]])],
                             [np.concatenate([lbw[k] * H_U / diag, -lbw[k] * W_U / diag])], 0.0, wk)
                    line_targets.append(("d+", 0))
                else:  # to (0, H_U)–(W_U, 0): H·x + W·y − W·H = 0
                    rows.add([np.concatenate([X + lvid[k], Y + lvid[k]])],
                             [np.concatenate([lbw[k] * H_U / diag, lbw[k] * W_U / diag])], W_U * H_U / diag, wk)
                    line_targets.append(("d-", 0))
        groups["composition"] = slice(start, rows.count)

        # (12) feature lines stay straight: every mesh edge on a line ⟂ its predicted normal
        hard = math.sqrt(cfg.hard_weight * gain) / D
        start = rows.count
        for k, edges in enumerate(mesh.line_edges):
            if len(edges) == 0 or k >= len(el.lines):
                continue
            ln = el.lines[k]
            # the normal predicted from the output aspect; a line through a (rigid,
            # isotropically scaled) object keeps the object's direction instead
            through = cfg.rigid_objects and any(_segment_hits_box(ln.p0, ln.p1, o.bbox) for o in el.objects)
            ks = (1.0, 1.0) if through else (sx, sy)
            d = np.array([(ln.p1[0] - ln.p0[0]) * ks[0], (ln.p1[1] - ln.p0[1]) * ks[1]])
            d /= np.linalg.norm(d)
            nx, ny = -d[1], d[0]
            a, b = edges[:, 0], edges[:, 1]
            rows.add(np.stack([X + b, X + a, Y + b, Y + a], 1), np.tile([nx, -nx, ny, -ny], (len(a), 1)), 0.0,
                     hard * cfg.line_stiffness)
        groups["lines"] = slice(start, rows.count)

        # (14) conflicting elements keep their relative positions
        start = rows.count
        for (va, ba, ca), (vb, bb, cb), axes in self._conflicts(el, mesh, obj_anchor, line_targets, W_S, H_S,
                                                                 W_U, H_U):
            for axis in axes:  # axis: unit vector in output coordinates
                ux, uy = axis
                delta = (ca[0] - cb[0]) * sx * ux + (ca[1] - cb[1]) * sy * uy
                cols = np.concatenate([X + va, X + vb, Y + va, Y + vb])
                vals = np.concatenate([ba * ux, -bb * ux, ba * uy, -bb * uy])
                rows.add([cols], [vals], delta, hard)
        groups["relative"] = slice(start, rows.count)

        A, c, w = rows.matrix()

        # hard constraints: boundary positions and scales, object scales (13)
        fixed = np.zeros(n_vars, bool)
        values = np.zeros(n_vars)
        bnd = mesh.boundary
        for bit, var, val in ((1, X, 0.0), (2, X, W_U), (4, Y, 0.0), (8, Y, H_U)):
            idx = np.flatnonzero((bnd & bit) > 0)
            fixed[var + idx] = True
            values[var + idx] = val
        # a triangle with an edge on the left or right side keeps s^y, on top or bottom s^x
        for bit, var, val in ((1, SY, sy), (2, SY, sy), (4, SX, sx), (8, SX, sx)):
            on = (bnd[T] & bit) > 0
            tri = np.flatnonzero(on.sum(1) >= 2)
            fixed[var + tri] = True
            values[var + tri] = val
        beta = self._beta(el, W_S, H_S, sx, sy) * beta_scale
        self._beta_last = beta
        in_obj = np.flatnonzero(mesh.object_of >= 0)
        for var in (SX, SY):
            fixed[var + in_obj] = True
            values[var + in_obj] = beta
        map_T, map_z0 = _rigid_map(mesh, fixed, values, beta, cfg.rigid_objects)
        return _Problem(mesh, n_vars, fixed, values, A, c, w, groups, map_T, map_z0), beta

    @staticmethod
    def _beta(el: Elements, W_S, H_S, sx, sy) -> float:
        """β = min(α, √(s^x s^y)) of eq. 13, α the saliency-weighted ideal zoom."""
        if not el.objects:
            return math.sqrt(sx * sy)
        num = den = 0.0
        for o in el.objects:
            f = o.area / (W_S * H_S)
            F = min(_PEAKS, key=lambda p: abs(p - f))
            s = math.sqrt(F / f) * math.sqrt(sx * sy)  # relative to I_S: the frame scales too
            num += o.weight * s
            den += o.weight
        alpha = num / den if den > 0 else math.sqrt(sx * sy)
        # the paper caps zoom-in at the frame's scale; a floor keeps objects from
        # collapsing when the ideal fraction is much smaller than what they fill
        beta = max(0.5 * math.sqrt(sx * sy), min(alpha, math.sqrt(sx * sy)))
        # and objects stay whole: each must still fit the output frame, measured from
        # the frame side it touches, if any
        W_U, H_U = sx * W_S, sy * H_S
        tol = 1e-6 * max(W_S, H_S)
        for o in el.objects:
            x0, y0, x1, y1 = o.bbox
            for lo, hi, ext_s, ext_u in ((x0, x1, W_S, W_U), (y0, y1, H_S, H_U)):
                if lo <= tol and hi >= ext_s - tol:
                    continue  # spans the frame: not rigid along this axis
                span = hi if lo <= tol else (ext_s - lo if hi >= ext_s - tol else hi - lo)
                beta = min(beta, 0.97 * ext_u / max(span, 1e-9))
        return float(beta)

    @staticmethod
    def _conflicts(el, mesh, obj_anchor, line_targets, W_S, H_S, W_U, H_U):
        """Pairs of elements whose pushes could cross (eq. 14), with the axes to keep.

        The paper calls two elements conflicted when they share a target (two objects on
        one power point, two lines on one power line) or when a line runs through an
        object. (Also holding together elements whose pushes would close the gap between
        them was tried: it held so much that elements hardly travelled; the fold-over
        repairs handle those meshes instead.)
        """
        diag = math.hypot(W_U, H_U)
        normal = {"h": (0.0, 1.0), "v": (1.0, 0.0), "d+": (H_U / diag, -W_U / diag), "d-": (H_U / diag, W_U / diag)}
        items = []  # (anchor, target, kind)
        for k, o in enumerate(el.objects):
            target = ("o", _nearest_third(o.centroid[0], W_S), _nearest_third(o.centroid[1], H_S))
            items.append(((obj_anchor[0][k], obj_anchor[1][k], np.array(o.centroid)), target, "o"))
        if el.lines:
            lv, lb = _element_anchor(mesh, np.array([ln.midpoint for ln in el.lines]))
        for i, ln in enumerate(el.lines):
            items.append(((lv[i], lb[i], np.array(ln.midpoint)), line_targets[i], line_targets[i][0]))
        out = []
        n_obj = len(el.objects)
        for i in range(len(items)):
            for j in range(i + 1, len(items)):
                (ai, ti, ki), (aj, tj, kj) = items[i], items[j]
                axes = []
                if ti == tj:  # one target for both
                    axes = [(1.0, 0.0), (0.0, 1.0)] if ki == "o" else [normal[ki]]
                elif (ki == "o") != (kj == "o"):  # an object and a line through it
                    o_i, l_i = (i, j) if ki == "o" else (j, i)
                    ln = el.lines[l_i - n_obj]
                    if _segment_hits_box(ln.p0, ln.p1, el.objects[o_i].bbox):
                        axes = [normal[items[l_i][2]]]
                if axes:
                    out.append((ai, aj, axes))
        return out

    # -- solve ---------------------------------------------------------------------
    @staticmethod
    def _normal(prob: _Problem):
        """K u = b: the normal equations over the unknowns the hard constraints leave."""
        Aw = sp.diags(prob.w) @ prob.A
        Au = (Aw @ prob.map_T).tocsc()
        rhs = prob.w * prob.c - Aw @ prob.map_z0
        K = (Au.T @ Au).tocsc()
        # a whisper of regularisation keeps K definite when a scale is unconstrained
        if K.shape[0]:
            K = K + sp.identity(K.shape[0], format="csc") * (1e-12 * K.diagonal().mean())
        return K, Au.T @ rhs

    def _solve(self, prob: _Problem):
        """Minimise the energy over the unknowns that the hard constraints leave."""
        t0 = time.perf_counter()
        K, b = self._normal(prob)
        t1 = time.perf_counter()
        # COLAMD orders this system with a third of the fill of MMD(AᵀA + A) (benchmarked)
        # (K is symmetric positive definite: no pivoting needed)
        lu = None  # None when the hard constraints fix everything (an object filling I_S)
        if K.shape[0]:
            try:
                lu = spla.splu(K, permc_spec="COLAMD", options=dict(SymmetricMode=True, DiagPivotThresh=0.0))
            except RuntimeError as e:  # SuperLU: "Factor is exactly singular"
                raise WarpError(f"the factorisation failed ({e})") from e
        t2 = time.perf_counter()
        u = np.zeros(0) if lu is None else lu.solve(b)
        if not np.isfinite(u).all():
            raise WarpError("the solve gave non-finite values")
        t3 = time.perf_counter()
        self._factor = (K, lu, u)
        z = prob.map_T @ u + prob.map_z0
        self._last_z = z
        N = prob.mesh.n_vertices
        V_U = np.stack([z[:N], z[N:2 * N]], 1)
        return V_U, {"unknowns": int(K.shape[0]), "assemble_ms": (t1 - t0) * 1e3, "factor_ms": (t2 - t1) * 1e3,
                     "solve_ms": (t3 - t2) * 1e3}

    @staticmethod
    def _signature(el: Elements) -> np.ndarray:
        pts = [o.centroid for o in el.objects] + [p for ln in el.lines for p in (ln.p0, ln.p1)]
        return np.asarray(pts, dtype=np.float64).reshape(-1, 2)

    def _warm_update(self, el: Elements, out_wh, saliency, t0) -> WarpResult | None:
        """The stream's warp: the last mesh M_S and the last factor, kept.

        While the elements, seen in I_S, have moved less than ``mesh_reuse`` of its
        width, the mesh is kept, the slightly changed system is assembled again, and
        conjugate gradients solve it with the last factorisation as preconditioner,
        from the last solution. A result that would fold, or a solve that does not
        converge, returns None: the caller then builds everything anew.
        """
        st = self._state
        if st is None:
            return None
        mesh, size_u, sig, (K0, lu, u0), stiff, tri_stiff, step = st
        sig_now = self._signature(el)
        if (lu is None or tuple(out_wh) != size_u or (mesh.width, mesh.height) != (el.width, el.height)
                or sig_now.shape != sig.shape or len(mesh.line_edges) != len(el.lines)
                or (sig_now.size and np.abs(sig_now - sig).max() > self.config.mesh_reuse * el.width)):
            return None
        cfg = self.config
        W_U, H_U = out_wh
        sx, sy = W_U / mesh.width, H_U / mesh.height
        prob, beta = self._assemble(mesh, el, out_wh, saliency, cfg.lam * stiff, cfg.mu * stiff, cfg.gain,
                                    tri_stiff=tri_stiff)
        t1 = time.perf_counter()
        K, b = self._normal(prob)
        if K.shape != K0.shape:
            return None
        t2 = time.perf_counter()
        iters = [0]

        def pcg(K, b, lu, u0):
            def count(_):
                iters[0] += 1

            M = spla.LinearOperator(K.shape, matvec=lu.solve, dtype=np.float64)
            u, info = spla.cg(K, b, x0=u0, rtol=1e-12, atol=0.0, maxiter=60, M=M, callback=count)
            return u if info == 0 and np.isfinite(u).all() else None

        u = pcg(K, b, lu, u0)
        if u is None:
            return None
        z = prob.map_T @ u + prob.map_z0
        N = mesh.n_vertices
        V_U = np.stack([z[:N], z[N:2 * N]], 1)
        repairs: tuple[str, ...] = ()
        new_step = None
        if step is not None and step[0] == "uniform":  # a shorter step from the uniform scaling
            V0 = mesh.vertices * [sx, sy]
            zb = self._blend_z(prob, V0, z, 0.0, sx, sy)
            t = self._max_step(mesh, V0, V_U, sx, sy)
            if t < 0.5 * step[-1]:
                return None  # the step shrank a lot: better to look at every repair again
            V_U, z = V0 + t * (V_U - V0), zb + t * (z - zb)
            repairs = (f"shorter step ({t:.0%} of the way to the solution)",)
            new_step = ("uniform", t)
        elif step is not None:
            # last frame was a shorter step from the pure retargeting: the same here,
            # both ends re-solved warm
            (Kb0, lub, ub0), stiff_b, shrink, t_prev = step
            pb, _ = self._assemble(mesh, el, out_wh, saliency, cfg.lam * stiff_b, cfg.mu * stiff_b, cfg.gain * 1e-4,
                                   beta_scale=shrink)
            Kb, bb = self._normal(pb)
            ub = pcg(Kb, bb, lub, ub0) if lub is not None and Kb.shape == Kb0.shape else None
            if ub is None:
                return None
            zb = pb.map_T @ ub + pb.map_z0
            V0 = np.stack([zb[:N], zb[N:2 * N]], 1)
            if self._foldovers(mesh, V0, sx, sy):
                return None
            t = self._max_step(mesh, V0, V_U, sx, sy)
            if t < 0.5 * t_prev:
                return None
            V_U, z = V0 + t * (V_U - V0), zb + t * (z - zb)
            repairs = (f"shorter step ({t:.0%} of the way to the solution)",)
            new_step = ((Kb0, lub, ub), stiff_b, shrink, t)
        t3 = time.perf_counter()
        if self._foldovers(mesh, V_U, sx, sy):
            return None
        self._last_z = z
        self._state = (mesh, size_u, sig, (K0, lu, u), stiff, tri_stiff, new_step)
        uniform = mesh.vertices * [sx, sy]
        stats = {"warm": True, "pcg_iterations": iters[0], "unknowns": int(K.shape[0]),
                 "assemble_ms": (t2 - t1) * 1e3 + (t1 - t0) * 1e3, "solve_ms": (t3 - t2) * 1e3, "mesh_ms": 0.0,
                 "warp_ms": (time.perf_counter() - t0) * 1e3}
        self.stats = stats
        return self._result(mesh, V_U, (W_U, H_U), sx, sy, prob, beta, uniform, repairs, stats)

    def _energy(self, prob: _Problem, V_U, beta, mesh: Mesh, sx, sy) -> float:
        """E_wp (eq. 11, normalised) of the solved layout, or (``beta=None``) of the
        uniformly scaled one, whose free scales are the frame's."""
        N, M = mesh.n_vertices, len(mesh.triangles)
        if beta is not None:
            z = self._last_z
        else:
            z = prob.fixed_values.copy()
            z[:N], z[N:2 * N] = V_U[:, 0], V_U[:, 1]
            z[2 * N:2 * N + M] = np.where(prob.fixed[2 * N:2 * N + M], z[2 * N:2 * N + M], sx)
            z[2 * N + M:] = np.where(prob.fixed[2 * N + M:], z[2 * N + M:], sy)
        r = prob.w * (prob.A @ z - prob.c)
        return float(r @ r)

    def _folded(self, mesh: Mesh, V_U, sx, sy) -> np.ndarray:
        """Which output triangles are inverted or degenerate."""
        a_s = triangle_areas(mesh.vertices, mesh.triangles) * sx * sy
        a_u = triangle_areas(V_U, mesh.triangles)
        return a_u <= self.config.min_area_ratio * a_s

    def _foldovers(self, mesh: Mesh, V_U, sx, sy) -> int:
        """How many output triangles are inverted or degenerate."""
        return int(np.count_nonzero(self._folded(mesh, V_U, sx, sy)))

    def _max_step(self, mesh: Mesh, V0, V1, sx, sy) -> float:
        """Largest t in [0, 1] (on a grid of 1/256) such that V0 + t (V1 − V0) keeps
        every triangle's area above ``min_area_ratio`` of its uniformly scaled area;
        V0 itself must be fold-free."""
        T = mesh.triangles
        floor = self.config.min_area_ratio * triangle_areas(mesh.vertices, T) * sx * sy
        p0, p1, p2 = (V0[T[:, k]] for k in range(3))
        d0, d1, d2 = ((V1 - V0)[T[:, k]] for k in range(3))
        e1, e2, f1, f2 = p1 - p0, p2 - p0, d1 - d0, d2 - d0

        def cross(a, b):
            return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]

        # 2·area(t) = c0 + c1 t + c2 t²; find where it falls to 2·floor
        c0 = cross(e1, e2) - 2 * floor
        c1 = cross(e1, f2) + cross(f1, e2)
        c2 = cross(f1, f2)
        ts = np.linspace(0.0, 1.0, 257)
        vals = c0[None] + c1[None] * ts[:, None] + c2[None] * ts[:, None] ** 2  # (257, T)
        ok = (vals > 0).all(1)
        first_bad = np.argmin(ok) if not ok.all() else len(ts)
        t = ts[max(0, first_bad - 1)]
        return float(t)

    def _blend_z(self, prob: _Problem, uniform, z, t, sx, sy):
        """The full variable vector of a blended layout (scales blended too)."""
        N, M = prob.mesh.n_vertices, len(prob.mesh.triangles)
        z0 = prob.fixed_values.copy()
        z0[:N], z0[N:2 * N] = uniform[:, 0], uniform[:, 1]
        z0[2 * N:2 * N + M] = np.where(prob.fixed[2 * N:2 * N + M], z0[2 * N:2 * N + M], sx)
        z0[2 * N + M:] = np.where(prob.fixed[2 * N + M:], z0[2 * N + M:], sy)
        return z0 + t * (z - z0)

    @staticmethod
    def _composition_energy(prob: _Problem, V_U) -> float:
        """The composition rows (8) of a layout: how far the elements still are."""
        g = prob.groups["composition"]
        N = prob.mesh.n_vertices
        z = np.zeros(prob.n_vars)
        z[:N], z[N:2 * N] = V_U[:, 0], V_U[:, 1]
        r = prob.w[g] * (prob.A[g] @ z - prob.c[g])
        return float(r @ r)

    # -- §6.4 ------------------------------------------------------------------------
    def _simplify(self, mesh: Mesh, V_U, threshold: float) -> Mesh | None:
        """Collapse edges of M_U shorter than ``threshold``; replay them on M_S."""
        import fast_simplification

        E = mesh_edges(mesh.triangles)
        length = np.hypot(*(V_U[E[:, 0]] - V_U[E[:, 1]]).T)
        b = mesh.boundary
        on_line = np.zeros(mesh.n_vertices, bool)
        for edges in mesh.line_edges:
            on_line[np.asarray(edges, dtype=np.int64).ravel()] = True
        corner = np.isin(b, (5, 6, 9, 10))
        cand = np.flatnonzero(length < threshold)
        cand = cand[np.argsort(length[cand])]
        used = np.zeros(mesh.n_vertices, bool)
        collapses = []
        for e in cand:
            i, j = E[e]
            if used[i] or used[j] or corner[i] or corner[j] or on_line[i] or on_line[j]:
                continue
            if (b[i] != 0 or b[j] != 0) and b[i] != b[j]:
                continue  # only along one side, or both inside: the border stays put
            used[i] = used[j] = True
            collapses.append((i, j))
        if not collapses:
            return None
        W, H = mesh.width, mesh.height
        floor = max(mesh.min_area, 1e-12 * W * H)
        pts3 = np.concatenate([mesh.vertices, np.zeros((mesh.n_vertices, 1))], 1).astype(np.float64)
        tris = mesh.triangles.astype(np.int64)
        collapses = np.asarray(collapses, dtype=np.int64)
        # a collapse can fold M_S itself (a triangle turned over or flattened): drop the
        # collapses next to such triangles and replay the rest; never flip or drop a
        # triangle, which would leave a hole or an overlap in the picture
        for _ in range(4):
            new_pts, new_tris, mapping = fast_simplification.replay_simplification(pts3, tris, collapses)
            Vn = np.asarray(new_pts, dtype=np.float64)[:, :2]
            Tn = np.asarray(new_tris, dtype=np.int32).reshape(-1, 3)
            mapping = np.asarray(mapping, dtype=np.int64)
            area = triangle_areas(Vn, Tn)
            bad = ~(area > floor)
            if not bad.any():
                break
            near = np.zeros(len(Vn), bool)
            near[Tn[bad].ravel()] = True
            collapses = collapses[~near[mapping[collapses[:, 0]]] & ~near[mapping[collapses[:, 1]]]]
            if len(collapses) == 0:
                return None
        else:
            return None
        if abs(area.sum() - W * H) > 1e-9 * W * H or not np.isfinite(Vn).all():
            return None
        bnd = ((Vn[:, 0] == 0) * 1 + (Vn[:, 0] == W) * 2 + (Vn[:, 1] == 0) * 4 + (Vn[:, 1] == H) * 8).astype(np.int8)
        line_edges = [mapping[np.asarray(e, dtype=np.int64)] if len(e) else e for e in mesh.line_edges]
        # re-tag triangles by their centroid's old triangle
        cent = Vn[Tn].mean(1)
        old_tri, _ = locate(mesh.vertices, mesh.triangles, cent)
        return Mesh(W, H, Vn, Tn, bnd, line_edges, mesh.object_of[old_tri], tolerance=mesh.tolerance,
                    min_area=mesh.min_area)


def _segment_hits_box(p0, p1, box) -> bool:
    from .mesh import clip_segment

    x0, y0, x1, y1 = box
    c = clip_segment(np.array(p0, float) - [x0, y0], np.array(p1, float) - [x0, y0], x1 - x0, y1 - y0)
    return c is not None


def warp_elements(elements_s: Elements, out_size_wh, *, config: WarpConfig | None = None, **kw) -> WarpResult:
    """One-shot warp (see :class:`WarpSolver`)."""
    return WarpSolver(config).update(elements_s, out_size_wh, **kw)
