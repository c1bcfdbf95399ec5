"""The optimal aesthetic warp (paper §6) with bounded distortion: one convex QP per mesh.

Unknowns are the vertex positions of M_U, each triangle's scales (s_t^x, s_t^y) and the
objects' scale β. The energy is eq. 11, E_co (eq. 8) + λ·E_sc (eq. 9) + μ·E_sm (eq. 10);
the boundary, the objects' similarities (eq. 13), straight lines (eq. 12) and the
relative positions of conflicting elements (eq. 14) are constraints. Beyond the paper,
every deformable triangle's Jacobian is bounded so that, with the global retarget scale
taken out, it stays near a similarity: s1/s2 ≤ ``max_anisotropy`` and both scales within
``scale_range`` (:mod:`engine.warp_system` derives the linear bounds). That makes fold-
overs impossible by construction, so there is no repair ladder. OSQP solves it; in a
stream the QP is set up once per mesh and later frames only move its targets
(``update(q=…)``, warm-started), so OSQP keeps its KKT factorisation.

The pipeline of :meth:`WarpSolver.update`: **mesh** (M_S over the protected regions and
straight edges, :mod:`engine.warp_inputs`) → **system** (:func:`build_system`) →
**solve** (OSQP) → **check** (finite, within the bounds, worth it). A result that is not
worth showing is the crop alone, with the reason in ``WarpResult.fallback``.

Normalisation of the weights
----------------------------
The paper's weights (ω = 0.1/0.1/0.03, λ = 1, μ = 0.5) mix squared pixels with
area-weighted Jacobian errors, so their balance depends on the picture size. Here

- distances of the composition term are divided by D = max(W_U, H_U): E_co is a
  fraction of the frame squared, whatever the resolution;
- the triangle weight σ̄(t) is its saliency times its share of the frame's area
  (Σ_t σ̄(t) ≤ 1), so E_sc and E_sm are area-averaged, dimensionless Jacobian errors;
- E_co is multiplied by ``gain``: with bounded Jacobians the deformation can no longer
  run away, so the gain only sets how eagerly the elements use the room the bounds give;
- ω_vb is 0.01 in the warp, a third of the paper's 0.03 (which the crop keeps). For one
  object the composition term's optimum lies at ω_vb / (ω_ob + ω_vb) of the way from its
  power point to the frame centre: 23 % with 0.03, about where the optimal crop already
  put it, so the warp would hardly move anything.

β (eq. 13) is an unknown here, pulled toward the paper's value ``min(α, √(s^x s^y))``
and bounded like the triangles' scales: a fixed β far from the background's scale would
leave the bounded background no way to fill the frame.

Numerical failures
------------------
A frame whose numbers fail (a singular system, a solver failure, a non-finite solution)
does not raise: :meth:`WarpSolver.update` forgets its kept state and returns the crop
alone (``ok=False``, ``fallback`` and ``reason`` say why). The next frame starts afresh.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse.linalg as spla

from .config import WarpConfig
from .distortion import Distortion, distortion
from .elements import Elements
from .mesh import Mesh, MeshConfig, build_mesh
from .warp_inputs import elements_in_window, protected_elements, straight_edges
from .warp_system import Frame, WarpSystem, build_system, frame_of, limits, structure_of, targets_for

__all__ = ["NUMERICAL_ERRORS", "WarpConfig", "WarpError", "WarpResult", "WarpSolver", "elements_in_window",
           "warp_elements"]


class WarpError(ArithmeticError):
    """The warp's numbers failed on this frame: a singular system, a solver failure, a
    non-finite solution."""


#: What a numerical failure of the mesh, the solve or the render can raise. Callers
#: that fall back to the crop alone catch exactly these (never a bare Exception):
#: ArithmeticError covers MeshError, WarpError, FloatingPointError (under
#: ``np.errstate(all='raise')``) and ZeroDivisionError; MatrixRankWarning is raised when
#: warnings are errors.
NUMERICAL_ERRORS = (ArithmeticError, np.linalg.LinAlgError, spla.MatrixRankWarning)


class _Infeasible(Exception):
    """No warp meets the constraints (with retargeting: the objects' similarities and the
    bounded background cannot fill the frame together)."""


@dataclass(frozen=True, eq=False)
class WarpResult:
    """The warped mesh: M_S in I_S pixels, M_U in output pixels, same triangles.

    ``fallback`` says why the result is the crop alone (the uniform scaling of I_S, two
    triangles), or is None when warped; ``ok`` is False only when the numbers failed.
    """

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
    fallback: str | None = None
    #: Which triangles move as their object's similarity (J = β·I by construction).
    rigid: np.ndarray | None = None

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
        d = self.distortion.to_dict()
        out = {"width": self.size_wh[0], "height": self.size_wh[1], "energy_before": self.energy_before,
               "energy": self.energy, "foldovers": self.foldovers, "repairs": list(self.repairs),
               "beta": self.beta, "vertices": len(self.source_vertices), "triangles": len(self.triangles),
               "max_anisotropy": d["max_anisotropy"], "stretched_share": d["stretched_share"],
               "min_scale": d["min_scale"], "max_scale": d["max_scale"], "fallback": self.fallback}
        if not self.ok:
            out["ok"], out["reason"] = False, self.reason
        if with_mesh:
            out["mesh"] = self.mesh_dict()
        return out


def crop_alone_result(el: Elements, size_u: tuple[int, int], reason: str, *, ok: bool = True,
                      stats: dict | None = None) -> WarpResult:
    """I_S's two triangles scaled uniformly to the output: the crop alone, and why."""
    W_S, H_S = float(el.width), float(el.height)
    W_U, H_U = size_u
    return WarpResult((int(round(W_S)), int(round(H_S))), (W_U, H_U),
                      np.array([[0.0, 0.0], [W_S, 0.0], [W_S, H_S], [0.0, H_S]]),
                      np.array([[0.0, 0.0], [W_U, 0.0], [W_U, H_U], [0.0, H_U]], dtype=np.float64),
                      np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32), math.nan, math.nan, 0, (),
                      math.sqrt(W_U / W_S * H_U / H_S), np.full(2, -1, dtype=np.int64),
                      [np.zeros((0, 2), dtype=np.int64) for _ in el.lines], dict(stats or {}), ok=ok,
                      reason=None if ok else reason, fallback=reason)


# ----------------------------------------------------------------------------------
# the pipeline's stages
# ----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MeshStage:
    """M_S and the elements it was built for: protected regions, feature lines and then
    straight edges (``n_feature`` feature lines first)."""

    mesh: Mesh
    elements: Elements
    n_feature: int
    ms: float


@dataclass(frozen=True, eq=False)
class WarpSolution:
    """What the QP solver gave: the full variable vector and how it got there."""

    z: np.ndarray
    x: np.ndarray
    y: np.ndarray
    status: str
    iterations: int
    setup_ms: float
    solve_ms: float
    step: float = 1.0  # how far toward OSQP's iterate the bounds let the result go


@dataclass(eq=False)
class WarmState:
    """What a stream keeps between frames for one mesh: the mesh, the frozen parts of
    the system, the system, the OSQP object (its KKT factorisation) and the last iterate."""

    stage: MeshStage
    frame: Frame
    system: WarpSystem
    qp: osqp.OSQP
    signature: np.ndarray
    x: np.ndarray
    y: np.ndarray


def _signature(el: Elements) -> np.ndarray:
    pts = [o.centroid for o in el.objects] + [p for ln in el.lines for p in (ln.p0, ln.p1)]
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)


def mesh_stage(el_s: Elements, cfg: WarpConfig, gray: np.ndarray | None, mesh: Mesh | None = None) -> MeshStage:
    """Build M_S over the protected regions, the feature lines and the straight edges."""
    t0 = time.perf_counter()
    W, H = el_s.width, el_s.height
    if mesh is not None:  # given: its lines are the feature lines, its tags are its own
        return MeshStage(mesh, el_s, len(el_s.lines), 0.0)
    prot = protected_elements(el_s, cfg.protect_margin * max(W, H), faces=cfg.protect_faces)
    extra = []
    if cfg.straight_edges and gray is not None and np.shape(gray)[:2] == (int(round(H)), int(round(W))):
        extra = straight_edges(gray, el_s.lines, max_count=cfg.straight_edges)
    el_mesh = Elements(W, H, objects=prot.objects, lines=tuple(el_s.lines) + tuple(extra))
    m = build_mesh(el_mesh, gray=gray, config=MeshConfig(edge_length=cfg.edge_for(W, H), canny=cfg.canny))
    return MeshStage(m, el_mesh, len(el_s.lines), (time.perf_counter() - t0) * 1e3)


def _qp(system: WarpSystem, cfg: WarpConfig) -> osqp.OSQP:
    qp = osqp.OSQP()
    qp.setup(system.P, system.q, system.C, system.l, system.h, verbose=False, polishing=False,
             eps_abs=cfg.eps, eps_rel=cfg.eps, max_iter=cfg.max_iter, warm_starting=True, check_termination=10,
             adaptive_rho=True)
    return qp


def solve(system: WarpSystem, qp: osqp.OSQP, warm: tuple[np.ndarray, np.ndarray] | None = None,
          setup_ms: float = 0.0) -> WarpSolution:
    """Run OSQP (warm-started from ``warm`` when given)."""
    t0 = time.perf_counter()
    if warm is not None:
        qp.warm_start(x=warm[0], y=warm[1])
    res = qp.solve(raise_error=False)
    ms = (time.perf_counter() - t0) * 1e3
    status = str(res.info.status)
    x = np.asarray(res.x, dtype=np.float64)
    if "primal infeasible" in status:
        raise _Infeasible(status)
    if "infeasible" in status or not np.isfinite(x).all():
        raise WarpError(f"OSQP: {status}")
    y = np.asarray(res.y, dtype=np.float64)
    inside, t = system.toward(x)  # exactly within the bounds, whatever the tolerance
    return WarpSolution(system.z(inside), x, y, status, int(res.info.iter), setup_ms, ms, t)


def sol_distortion(system: WarpSystem, sol: WarpSolution) -> Distortion:
    """The distortion of a solution's whole mesh (measured once, kept on the solution)."""
    d = sol.__dict__.get("_distortion")
    if d is None:
        m = system.mesh
        sx, sy = system.size_u[0] / m.width, system.size_u[1] / m.height
        d = distortion(m.vertices, system.vertices(sol.z), m.triangles, (sx, sy))
        object.__setattr__(sol, "_distortion", d)
    return d


def check(system: WarpSystem, sol: WarpSolution, cfg: WarpConfig) -> str | None:
    """Why this solution is not shown (None when it is): off its bounds, or not worth it."""
    V = system.vertices(sol.z)
    if not np.isfinite(V).all():
        raise WarpError("the solve gave non-finite vertex positions")
    m = system.mesh
    free = ~system.rigid_tri
    sx, sy = system.size_u[0] / m.width, system.size_u[1] / m.height
    if free.all() or abs(sx - sy) <= 1e-12 * sx:  # rigid triangles are β·I, inside the limits (β is bounded)
        d = sol_distortion(system, sol)
    else:
        d = distortion(m.vertices, V, m.triangles[free], (sx, sy)) if free.any() else None
    r, (lo, hi), _ = limits(cfg, (sx, sy))
    tol = 0.02
    if d is not None and (d.foldovers or d.max_anisotropy > r + tol or d.min_scale < lo - tol
                          or d.max_scale > hi + tol):
        return (f"the bounded warp did not converge within its limits (OSQP {sol.status} after "
                f"{sol.iterations} iterations: s1/s2 up to {d.max_anisotropy:.2f}); the crop is shown alone")
    soft = free & (m.object_of >= 0)  # object triangles that are not similarities by construction
    if soft.any():
        a = distortion(m.vertices, V, m.triangles[soft]).max_anisotropy  # nothing taken out: the shape itself
        if a > cfg.max_object_anisotropy:
            # with rigid objects, the deformable ones are those reaching two opposite sides
            why = (": it reaches two opposite sides of the crop, so it would take the output's change of aspect"
                   if cfg.rigid_objects and abs(sx - sy) > 1e-12 * sx else "")
            return (f"the bounded warp would stretch an object (s1/s2 up to {a:.2f}, over "
                    f"{cfg.max_object_anisotropy:.2f}{why}); the crop is shown alone")
    if abs(sx - sy) > 1e-12 * sx:
        return None  # retargeting: the crop alone would stretch the objects, the warp keeps them
    before = system.energy(system.uniform(), "composition")
    after = system.energy(sol.z, "composition")
    if before <= 0 or after > (1.0 - cfg.min_gain) * before:
        gained = 0.0 if before <= 0 else 1.0 - after / before
        share = "under 1%" if gained < 0.005 else f"only {gained:.0%}"  # not "only -0%" when it gains nothing
        return (f"the bounded warp would remove {share} of the composition energy the crop leaves "
                f"(under {cfg.min_gain:.0%}); the crop is shown alone")
    return None


# ----------------------------------------------------------------------------------
# the operator
# ----------------------------------------------------------------------------------
class WarpSolver:
    """The warp operator of §6, kept across frames: mesh → system → solve → check.

    Examples
    --------
    >>> from engine.elements import Elements, SalientObject
    >>> el = Elements(320, 240, objects=(SalientObject.from_bbox((140, 100, 180, 140)),))
    >>> res = WarpSolver().update(el, (320, 240))
    >>> res.foldovers, res.distortion.max_anisotropy <= 1.2, res.fallback is None
    (0, True, True)
    """

    def __init__(self, config: WarpConfig | None = None) -> None:
        self.config = config or WarpConfig()
        self.warm: WarmState | None = None
        self.stats: dict = {}

    def reset(self) -> None:
        """Forget the kept mesh and QP."""
        self.warm = None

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
            I_S in grey: Canny points of the mesh, and its straight edges.
        saliency : ndarray of shape (h, w), float, optional
            A saliency map of I_S for the triangle weights σ(t).
        mesh : Mesh, optional
            A mesh M_S to use instead of building one.
        warm : bool
            A frame of a stream: keep the last M_S and QP while the elements barely
            moved (see ``mesh_reuse``); ``stats['warm']`` says whether it did.

        Returns
        -------
        result : WarpResult
            With ``fallback`` set when the result is the crop alone; ``ok=False`` when
            the frame's numbers failed (see ``NUMERICAL_ERRORS``), and the kept state is
            then forgotten.
        """
        W_U, H_U = (int(v) for v in out_size_wh)
        if W_U < 1 or H_U < 1:
            raise ValueError(f"out_size_wh must be positive, got {out_size_wh}")
        t0 = time.perf_counter()
        try:
            return self._update(elements_s, (W_U, H_U), gray, saliency, mesh, warm, t0)
        except NUMERICAL_ERRORS as e:
            self.reset()  # one bad frame: forget the kept mesh and QP, give the crop alone
            why = (str(e).strip().splitlines() or [""])[0][:200]
            reason = f"the warp failed on this frame ({type(e).__name__}: {why}); the crop is shown alone"
            self.stats = {"warm": False, "failed": reason, "warp_ms": (time.perf_counter() - t0) * 1e3}
            return crop_alone_result(elements_s, (W_U, H_U), reason, ok=False, stats=self.stats)

    def _update(self, el: Elements, size_u, gray, saliency, mesh, warm, t0) -> WarpResult:
        cfg = self.config
        sx, sy = size_u[0] / el.width, size_u[1] / el.height
        if max(sx / sy, sy / sx) > cfg.max_retarget:
            self.reset()
            self.stats = {"warm": False, "warp_ms": (time.perf_counter() - t0) * 1e3}
            return crop_alone_result(el, size_u, f"the output's aspect differs from the crop's by "
                                     f"{max(sx / sy, sy / sx):.2f}x, more than the bounded warp takes on "
                                     f"({cfg.max_retarget:g}x); the crop is shown alone", stats=self.stats)
        try:
            return self._solve(el, size_u, gray, saliency, mesh, warm, t0)
        except _Infeasible:
            self.reset()
            self.stats = {"warm": False, "warp_ms": (time.perf_counter() - t0) * 1e3}
            return crop_alone_result(el, size_u, "no warp keeps the objects' shapes within the distortion limits at "
                                     "this output size; the crop is shown alone", stats=self.stats)

    def _solve(self, el: Elements, size_u, gray, saliency, mesh, warm, t0) -> WarpResult:
        cfg = self.config
        kept = self._reusable(el, size_u) if warm and mesh is None else None
        reused = kept is not None
        if reused:
            kept.system.retarget(targets_for(kept.system, el, kept.frame, cfg))
            kept.qp.update(q=kept.system.q)
            sol = solve(kept.system, kept.qp, (kept.x, kept.y))
            stage, system = kept.stage, kept.system
        else:
            stage = mesh_stage(el, cfg, gray, mesh)
            t1 = time.perf_counter()
            fr = frame_of(stage.mesh, el, stage.elements, stage.n_feature, saliency, cfg.background_saliency)
            system = build_system(stage.mesh, el, stage.elements, fr, size_u, cfg)
            qp = _qp(system, cfg)
            sol = solve(system, qp, setup_ms=(time.perf_counter() - t1) * 1e3)
            kept = WarmState(stage, fr, system, qp, _signature(el), sol.x, sol.y) if warm else None
        if kept is not None:
            kept.x, kept.y = sol.x, sol.y
        self.warm = kept
        why = check(system, sol, cfg)
        self.stats = {"warm": reused, "mesh_ms": 0.0 if reused else stage.ms, "setup_ms": sol.setup_ms,
                      "solve_ms": sol.solve_ms, "iterations": sol.iterations, "status": sol.status,
                      "step": sol.step,
                      "unknowns": system.n_u, "constraints": int(system.C.shape[0]),
                      "straight_edges": len(stage.elements.lines) - stage.n_feature,
                      "warp_ms": (time.perf_counter() - t0) * 1e3}
        if why is not None:
            return crop_alone_result(el, size_u, why, stats=self.stats)
        return self._result(stage, system, sol)

    def keeps(self, elements_s: Elements, out_size_wh: tuple[int, int]) -> bool:
        """Whether ``update(..., warm=True)`` would solve this frame on the kept mesh and
        QP (then it needs no picture: the caller may skip making ``gray``)."""
        return self._reusable(elements_s, tuple(int(v) for v in out_size_wh)) is not None

    def _reusable(self, el: Elements, size_u) -> WarmState | None:
        """The kept state, if this frame's elements are those it was built for, barely moved
        (asked once per frame: :meth:`keeps` and then :meth:`update` get the same answer)."""
        last = self.__dict__.get("_asked")
        if last is not None and last[0] is el and last[1] == tuple(size_u) and last[2] is self.warm:
            return last[3]
        got = self._reuse_check(el, size_u)
        self._asked = (el, tuple(size_u), self.warm, got)
        return got

    def _reuse_check(self, el: Elements, size_u) -> WarmState | None:
        k = self.warm
        if k is None:
            return None
        m = k.stage.mesh
        sig = _signature(el)
        # valid for this frame's content: every element within mesh_reuse of where the mesh
        # was built for it, and so every object still inside its protected region
        cfg = self.config
        reach = min(cfg.mesh_reuse * el.width, 0.5 * cfg.protect_margin * max(el.width, el.height))
        if (tuple(size_u) != k.system.size_u or (m.width, m.height) != (el.width, el.height)
                or sig.shape != k.signature.shape or k.stage.n_feature != len(el.lines)
                or (sig.size and np.abs(sig - k.signature).max() > reach)):
            return None
        return k if structure_of(el, k.stage.n_feature) == k.frame.structure else None

    def _result(self, stage: MeshStage, system: WarpSystem, sol: WarpSolution) -> WarpResult:
        mesh, (W_U, H_U) = stage.mesh, system.size_u
        V = system.vertices(sol.z).copy()
        b = mesh.boundary  # boundary vertices exactly on the output frame
        V[(b & 1) > 0, 0], V[(b & 2) > 0, 0] = 0.0, W_U
        V[(b & 4) > 0, 1], V[(b & 8) > 0, 1] = 0.0, H_U
        res = WarpResult((int(round(mesh.width)), int(round(mesh.height))), (W_U, H_U), mesh.vertices.copy(), V,
                         mesh.triangles.copy(), system.energy(system.uniform()), system.energy(sol.z), 0, (),
                         float(sol.z[system.layout.B]), mesh.object_of.copy(), mesh.line_edges[:stage.n_feature],
                         dict(self.stats), rigid=system.rigid_tri.copy())
        object.__setattr__(res, "_distortion", sol_distortion(system, sol))  # the boundary snap moves < 1e-9 px
        folds = res.distortion.foldovers
        if folds:  # bounded triangles cannot fold, rigid ones are similarities: numbers went wrong
            raise WarpError(f"{folds} output triangles fold over")
        return res


def warp_elements(elements_s: Elements, out_size_wh, *, config: WarpConfig | None = None, **kw) -> WarpResult:
    """One-shot warp (see :class:`WarpSolver`)."""
    return WarpSolver(config).update(elements_s, out_size_wh, **kw)
