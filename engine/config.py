"""The engine's parameters: one frozen dataclass per concern, every field checked.

- :class:`DetectConfig`: the element stage (§4.2; :mod:`engine.detect`, :mod:`engine.objects`).
- :class:`CropConfig`: the crop operator (§5, eqs. 5–7; :mod:`engine.crop`).
- :class:`WarpConfig`: the warp operator (§6, eqs. 8–14; :mod:`engine.warp`).
- :class:`CoachConfig`: the viewfinder coach (:mod:`engine.coach`).
- :class:`HeadShouldersConfig`: a person's head and shoulders estimated from a face box,
  as the element stage joins a person, the crop holds one and the warp protects one
  (:func:`engine.warp_inputs.head_and_shoulders`).

The stream's own parameters (``StreamConfig``, ``SmoothingConfig``) live with the stream,
and the mesh's (``MeshConfig``) with the mesh. Each stage's module re-exports its config,
so ``from engine.crop import CropConfig`` keeps working. A field that is not a number of
the kind and range documented raises ValueError naming it, as does an unknown keyword
(the dataclass's own TypeError).

Examples
--------
>>> CropConfig(top_k=3).top_k
3
>>> DetectConfig(face_saliency=1.5)
Traceback (most recent call last):
...
ValueError: face_saliency must lie in [0.0, 1.0], got 1.5
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .geometry import SIZE_PEAKS
from .validate import check_bool, check_int, check_number, check_numbers

__all__ = ["HEAD_SHOULDERS", "MAX_ASPECT", "CoachConfig", "CropConfig", "DetectConfig", "HeadShouldersConfig",
           "WarpConfig", "aspect_in_limits", "check_aspect"]

#: The most elongated window aspect the crop takes, either way (20:1 or 1:20).
MAX_ASPECT = 20.0


def aspect_in_limits(aspect_wh) -> bool:
    """Whether ``aspect_wh`` (width, height) lies between 1:MAX_ASPECT and MAX_ASPECT:1,
    the crop window's limits.

    Examples
    --------
    >>> aspect_in_limits((16, 9)), aspect_in_limits((1, 21))
    (True, False)
    """
    return 1.0 / MAX_ASPECT <= aspect_wh[0] / aspect_wh[1] <= MAX_ASPECT


def check_aspect(aspect_wh, name: str) -> None:
    """Raise ValueError unless ``aspect_wh`` (width, height) lies between 1:MAX_ASPECT and
    MAX_ASPECT:1; the message begins with ``name``.

    Examples
    --------
    >>> check_aspect((16, 9), "aspect_wh")
    >>> check_aspect((30, 1), "aspect 30:1")
    Traceback (most recent call last):
    ...
    ValueError: aspect 30:1 is 30:1; it must lie between 1:20 and 20:1
    """
    ratio = aspect_wh[0] / aspect_wh[1]
    if not aspect_in_limits(aspect_wh):
        raise ValueError(f"{name} is {ratio:.3g}:1; it must lie between 1:{MAX_ASPECT:g} and {MAX_ASPECT:g}:1")


# ----------------------------------------------------------------------------------
# A person from a face (shared by the element stage, the crop and the warp)
# ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class HeadShouldersConfig:
    """The proportions of a person's head and shoulders, from a frontal face box.

    All are in face widths (``w``) or face heights (``h``) of the box ``(x0, y0, x1, y1)``.
    The defaults follow the usual canon: a head is about a third of the shoulders'
    width, and the region reaches about where a portrait's chest begins. The element
    stage (joining a person's objects), the crop (never cutting a person at the neck)
    and the warp (protecting the person) must agree on the region, so they share one
    instance, :data:`HEAD_SHOULDERS`.

    Parameters
    ----------
    head_side : float
        The head is the face box widened by this many ``w`` on each side; in [0, 2].
    head_top : float
        ... from this many ``h`` above the box (hair, the top of the head); in [0, 2] ...
        A face detector's box runs from about the brows to the chin, some 13 cm of an
        adult's 23 cm from chin to crown, so the crown lies about 0.75 of the box above
        it, and hair a little higher. On the marked photos the tops of the heads lie
        0.25 (a man of two_people_grey), 0.44 (the astronaut) and 0.75 (the cameraman,
        turned, so YuNet's box is shorter) of the element stage's face box above it; at
        0.4 every crop of the cameraman cut his hair.
    chin : float
        ... to this many ``h`` below it (the chin); in [0, 1].
    neck : float
        The shoulders begin this many ``h`` below the chin, as wide as the head; in [0, 2].
    shoulder_drop : float
        Their outer corners lie this many ``h`` lower still; in [0, 2].
    shoulder_side : float
        The shoulders reach this many ``w`` either side of the face's centre; in
        [0.5 + ``head_side``, 10] (so they are at least as wide as the head).
    body_depth : float
        The region ends this many ``h`` below the chin; in [``neck`` +
        ``shoulder_drop``, 10].
    """

    head_side: float = 0.25
    head_top: float = 0.8
    chin: float = 0.15
    neck: float = 0.25
    shoulder_drop: float = 0.3
    shoulder_side: float = 1.5
    body_depth: float = 1.5

    def __post_init__(self) -> None:
        for name, hi in (("head_side", 2.0), ("head_top", 2.0), ("chin", 1.0), ("neck", 2.0),
                         ("shoulder_drop", 2.0)):
            check_number(self, name, 0.0, hi)
        check_number(self, "shoulder_side", 0.5 + self.head_side, 10.0)
        check_number(self, "body_depth", self.neck + self.shoulder_drop, 10.0)


#: The one head-and-shoulders model the stages share.
HEAD_SHOULDERS = HeadShouldersConfig()


# ----------------------------------------------------------------------------------
# Elements (§4.2)
# ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class DetectConfig:
    """Parameters of the element stage.

    Parameters
    ----------
    max_side : int
        Frames are analysed on a copy whose long side is at most this (coordinates are
        reported in the input's pixels); at least 16.
    object_side : int
        Long side of the copy on which objects are found (:mod:`engine.objects`); at
        least 16.
    min_object_area : float
        Objects under this fraction of the frame are dropped; in [0, 1].
    opening : float
        Radius, as a fraction of the short side, of the opening that cuts thin strips
        (a horizon's glow) off the candidates; in [0, 0.5].
    backdrop_share : float
        A colour holding this share of both the left and the right side of the frame is
        the backdrop's (rule 2 of :mod:`engine.objects`); in (0, 1].
    levels : int
        Colour-saliency levels at which candidates are cut: Otsu's and ``levels - 1``
        more towards the peak (and half of Otsu's, always); at least 1.
    keep_ratio : float
        Candidates scoring under this fraction of the best one are not objects; in [0, 1].
    enclosed_grow : bool
        No longer used; accepted so that callers that set it keep working. It grouped a
        plain subject's inside with its outline in the viewfinder; the colour saliency
        of :mod:`engine.objects` does that in every mode.
    max_objects : int
        At most this many objects, the most salient (area-weighted) first; at least 0.
    elongation : float
        An object whose principal axes differ by this ratio also gives a line; if it
        also spans ``line_object_span`` of the frame's long side, it is a line only. At
        least 1.
    line_object_span : float
        The share of the frame's long side that an elongated object's line must span to
        be a feature line instead of an object (§4.2: a road, a fence); in [0, 2].
    outline_tolerance : float
        An object's outline is simplified (Douglas–Peucker) to within this fraction of
        its perimeter; in [0, 0.1].
    min_contrast : int
        A working copy whose grey levels (0–255, any channel) span less than this is
        uniform: nothing stands out and no element is looked for; in [0, 255].
    faces : bool
        Run the face detector.
    face_side : int
        Long side of the grey copy the face detector sees; at least 16.
    face_min_side : int
        Faces smaller than this, in pixels of that copy, are not looked for; at least 1.
    face_saliency : float
        The saliency, at least, of the object that a face and its person's objects
        become (a face is what a viewer looks at first); in [0, 1].
    head_share : float
        An object lying this share or more within a face's head and shoulders
        (:class:`HeadShouldersConfig`) is part of the person; in (0, 1].
    shoulder_cover : float
        An object covering this share of a face's shoulders (the head-and-shoulders
        region below the chin), and not rising above the head, is the person's body;
        in (0, 1].
    lines : bool
        Run the line detector.
    line_side : int
        Long side of the grey copy the line detector sees (224); at least 16. A line
        found on a smaller copy than the frame is placed on the frame's own pixels
        (:func:`engine.lines.refine_segments`), so its position is the frame's to a
        fraction of a pixel. 320 cost half of 640's FastLineDetector time (a median of
        1.7 against 3.4 ms on one core, the shared photos at 640 × 480) with the same
        closed-loop coach figures (``tools/eval_coach.py``); 224 costs about 0.5 ms less
        again (the line finding: 1.6 against 2.1 ms; its grey copy is the faces' 320-px
        one brought down by INTER_LINEAR, :func:`engine.detect._grey_at`, as OpenCV's
        area averaging to 224 would cost as much as that saves) with the same element
        figures (``tools/eval_elements.py``: horizons of 600 hard scenes, three seeds, 570
        against 571 with GBVS and 568 against 570 with ONNX; the labelled photos' figures
        unchanged) and the coach's acceptance lines.
    line_canny : tuple of float
        The low and high hysteresis thresholds of the Canny step inside the line
        detector (grey levels, 0–1000).
    min_line_length : float
        Lines shorter than this fraction of the frame's long side are dropped; in [0, 1].
    max_lines : int
        At most this many lines from the line detector, the most salient first; at
        least 0 (lines fitted to objects come on top).
    """

    max_side: int = 1024
    object_side: int = 128
    min_object_area: float = 0.003
    opening: float = 0.015
    backdrop_share: float = 0.05
    levels: int = 4
    keep_ratio: float = 0.25
    enclosed_grow: bool = False
    max_objects: int = 4
    elongation: float = 3.0
    line_object_span: float = 0.5
    outline_tolerance: float = 0.004
    min_contrast: int = 4
    faces: bool = True
    face_side: int = 320
    face_min_side: int = 28
    face_saliency: float = 0.95
    head_share: float = 0.5
    shoulder_cover: float = 0.3
    lines: bool = True
    line_side: int = 224
    line_canny: tuple[float, float] = (100.0, 200.0)
    min_line_length: float = 0.15
    max_lines: int = 3

    def __post_init__(self) -> None:
        for name in ("max_side", "object_side", "face_side", "line_side"):
            check_int(self, name, 16)
        check_int(self, "max_objects", 0)
        check_int(self, "max_lines", 0)
        check_int(self, "levels", 1)
        check_number(self, "backdrop_share", 0.0, 1.0, lo_open=True)
        check_number(self, "keep_ratio", 0.0, 1.0)
        check_number(self, "min_object_area", 0.0, 1.0)
        check_number(self, "opening", 0.0, 0.5)
        check_number(self, "elongation", 1.0, math.inf)
        check_number(self, "line_object_span", 0.0, 2.0)
        check_number(self, "outline_tolerance", 0.0, 0.1)
        check_int(self, "min_contrast", 0)
        check_number(self, "min_contrast", 0, 255)
        check_int(self, "face_min_side", 1)
        check_number(self, "face_saliency", 0.0, 1.0)
        check_number(self, "head_share", 0.0, 1.0, lo_open=True)
        check_number(self, "shoulder_cover", 0.0, 1.0, lo_open=True)
        check_numbers(self, "line_canny", 2, 0.0, 1000.0)
        check_number(self, "min_line_length", 0.0, 1.0)
        for name in ("enclosed_grow", "faces", "lines"):
            check_bool(self, name)


# ----------------------------------------------------------------------------------
# The crop (§5)
# ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CropConfig:
    """Parameters of the crop operator.

    Parameters
    ----------
    min_scale : float or None
        Smallest window width as a fraction of the widest window of the target aspect
        that fits the frame, in (0, 1]. None takes the elements' own ``min_scale``, else
        ``default_min_scale``.
    default_min_scale : float
        The smallest window width when neither the config nor the elements give one
        (the same fraction); in (0, 1].
    max_scale : float
        Largest window width, as the same fraction (1: the widest window); in (0, 1].
    aspect_wh : tuple of float or None
        Target aspect as ``(width, height)``, e.g. ``(16, 9)``, between 1:20 and 20:1
        (``MAX_ASPECT``); None keeps the frame's.
    top_k : int
        How many alternative framings to return; at least 0.
    distinct_iou : float
        Two windows whose IoU is at least this are the same framing; in (0, 1].
    weights : tuple of float
        ``(ω_ob, ω_li, ω_vb, ω_sz)`` of eq. 5, non-negative; the paper's §7 values by
        default.
    size_peaks : tuple of float
        The area fractions ``F1 < F2 < F3`` of §4.1, in (0, 1].
    keep_margin : float
        Every window keeps the objects this fraction of the frame's long side clear of
        its edges (their union box, grown by it, must fit inside); in [0, 0.5).
    plane_margin : float
        E_sz jumps where an object's share of the window crosses the middle of two size
        peaks (a *size plane*). An optimum on such a plane is kept this fraction of the
        width on its good side, so that an area a few percent off (a detected outline)
        still falls on that side; 0 keeps it just inside (the exact optimum). In [0, 0.5).
    exclusion : float or None
        ω_ex, the weight of E_ex: the crop may leave an object out, wholly, at the cost
        ``ω_ex · σ̄_o / Σσ̄`` (its share of the objects' saliency mass, eq. 1's σ̄ =
        saliency × area), so a small or weak object no longer forces the window out to
        the full frame. None keeps every object, as eq. 7 does. At least 0.
    exclusion_scale : float or None
        The length, in pixels, that E_ex is measured in (it is ``ω_ex · share · L²``
        in pixels squared, like E_cr): the frame's long side by default. A caller
        that scores windows in a larger virtual frame (the coach) pins it to the real
        frame's, so that leaving an object out costs what it costs in the crop.
        Positive.
    shortcuts : bool
        Answer a region without OSQP when an exact, certified answer is at hand: its
        minimum with no or one active constraint (closed form), or, in a stream, the
        active set it had last frame. False sends every region to OSQP.
    view_width : float or None
        None scores a window as eq. 5 does, in the frame's pixels: every term but E_sz
        shrinks with the window (a window half as wide, with the elements in the same
        places relative to it, has a quarter of the energy), so smaller windows are
        favoured. Set, a window is scored as the picture it makes when shown this many
        pixels wide: E_cr and E_ex times ``(view_width / w)²``, the same for a window
        and for a zoomed copy of it. The viewfinder coach, whose windows are the next
        pictures a camera takes, compares them so. Still exact: per region of eq. 6
        the scaled energy is a convex quadratic of ``(x, y, 1) / w`` (see
        :class:`engine.crop.CropSolver`). Positive.
    """

    min_scale: float | None = None
    aspect_wh: tuple[float, float] | None = None
    top_k: int = 2
    distinct_iou: float = 0.8
    weights: tuple[float, float, float, float] = (0.1, 0.1, 0.03, 0.01)
    size_peaks: tuple[float, float, float] = SIZE_PEAKS
    shortcuts: bool = True
    keep_margin: float = 0.0
    plane_margin: float = 0.0
    max_scale: float = 1.0
    exclusion: float | None = 0.02
    exclusion_scale: float | None = None
    default_min_scale: float = 0.5
    view_width: float | None = None

    def __post_init__(self) -> None:
        if self.view_width is not None:
            check_number(self, "view_width", 0.0, math.inf, lo_open=True)
        if self.exclusion is not None and not (isinstance(self.exclusion, (int, float))
                                               and math.isfinite(self.exclusion) and self.exclusion >= 0):
            raise ValueError(f"exclusion must be None or a non-negative number, got {self.exclusion!r}")
        if self.exclusion_scale is not None and not (isinstance(self.exclusion_scale, (int, float))
                                                     and math.isfinite(self.exclusion_scale)
                                                     and self.exclusion_scale > 0):
            raise ValueError(f"exclusion_scale must be None or a positive number, got {self.exclusion_scale!r}")
        if not (isinstance(self.max_scale, (int, float)) and 0.0 < self.max_scale <= 1.0):
            raise ValueError(f"max_scale must lie in (0, 1], got {self.max_scale!r}")
        if not (isinstance(self.plane_margin, (int, float)) and 0.0 <= self.plane_margin < 0.5):
            raise ValueError(f"plane_margin must lie in [0, 0.5), got {self.plane_margin!r}")
        if not (isinstance(self.keep_margin, (int, float)) and math.isfinite(self.keep_margin)
                and 0.0 <= self.keep_margin < 0.5):
            raise ValueError(f"keep_margin must lie in [0, 0.5), got {self.keep_margin!r}")
        if self.min_scale is not None:
            check_number(self, "min_scale", 0.0, 1.0, lo_open=True)
        check_number(self, "default_min_scale", 0.0, 1.0, lo_open=True)
        if self.aspect_wh is not None:
            check_numbers(self, "aspect_wh", 2, 0.0, math.inf)
            if not all(v > 0 for v in self.aspect_wh):
                raise ValueError(f"aspect_wh must be two positive numbers, got {self.aspect_wh}")
            check_aspect(self.aspect_wh, "aspect_wh")
        if not isinstance(self.top_k, int) or isinstance(self.top_k, bool) or self.top_k < 0:
            raise ValueError(f"top_k must be a non-negative int, got {self.top_k!r}")
        check_number(self, "distinct_iou", 0.0, 1.0, lo_open=True)
        check_numbers(self, "weights", 4, 0.0, math.inf)
        check_numbers(self, "size_peaks", 3, 0.0, 1.0)
        f1, f2, f3 = self.size_peaks
        if not 0.0 < f1 < f2 < f3 <= 1.0:
            raise ValueError(f"size_peaks must satisfy 0 < F1 < F2 < F3 <= 1, got {self.size_peaks}")
        check_bool(self, "shortcuts")


# ----------------------------------------------------------------------------------
# The warp (§6)
# ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class WarpConfig:
    """Parameters of the warp operator (see :mod:`engine.warp`'s notes on normalisation).

    Parameters
    ----------
    edge_length : float or None
        Average mesh edge length in I_S pixels (15–35 in the paper; checked by
        ``MeshConfig``). None picks the length that gives about ``target_vertices``
        vertices (about 32 px at 640×480).
    target_vertices : int
        The mesh size aimed at when ``edge_length`` is None; in [16, 100000].
    weights : tuple of float
        ``(ω_ob, ω_li, ω_vb)`` of eq. 8 (ω_vb a third of the paper's, see the notes),
        non-negative.
    lam, mu : float
        λ and μ of eq. 11; positive.
    gain : float
        Multiplier of the (normalised) composition term; positive.
    background_saliency : float
        Saliency of triangles outside every object when no saliency map is given; in [0, 1].
    object_stiffness : float
        Weight of the scaling term (9) inside objects that are not rigid; at least 0.
    mesh_reuse : float
        In a stream (``update(..., warm=True)``): the mesh and the QP are kept while no
        element moved more than this fraction of I_S's width, nor more than half the
        protection margin (so that each object still lies in its protected region); in
        [0, 1].
    rigid_objects : bool
        Objects move as similarities v = β·p + τ (their triangles' J_t = G_t = β·I).
    canny : bool
        Mesh points on Canny edges of I_S (§6.1).
    max_anisotropy : float
        Bound on every deformable triangle's s1/s2, in (1, 2]. 1.2 keeps the whole
        picture out of the "stretched" count (``Distortion.stretched_share``, s1/s2 > 1.2).
    scale_range : tuple of float
        Bounds ``(lo, hi)`` on s2 and s1, against the global scale; ``0 < lo < 1 < hi``.
    max_rotation : float
        Bound on the rotation part q of J' (0.05: about 3°); in [0, 0.49].
    max_retarget : float
        The largest change of aspect, max(s^x/s^y, s^y/s^x), that the warp takes on
        (Fig. 7 shows 0.8–1.2); beyond it the result is the crop alone. In [1, 10].
    beta_weight : float
        Weight of the pull of β toward eq. 13's value; positive.
    boundary_stiffness : float
        Weight, relative to (9), that keeps a boundary triangle's scale along its side
        at the frame's (the paper's hard constraint, here a heavy soft one); positive.
    protect_margin : float
        An object's protected region is its shape dilated by this fraction of I_S's
        longer side; in [0, 0.49].
    protect_faces : bool
        A face also protects its estimated head and shoulders (:class:`HeadShouldersConfig`).
    straight_edges : int
        At most this many strong straight edges of I_S (besides the feature lines) stay
        straight; 0 turns them off.
    max_object_anisotropy : float
        The largest s1/s2, with nothing taken out, of an object's triangle in a shown
        warp: objects keep their shape. Rigid objects are similarities by construction;
        one reaching two opposite sides of I_S is deformable along that axis, and when
        retargeting it would take the output's change of aspect: then the warp is not
        shown (the crop alone, at the output's aspect). In [1, 2].
    min_gain : float
        The warp is shown only if it removes at least this share of the composition
        energy that the crop alone leaves; else the result is the crop alone. (Not when
        retargeting: there the crop alone would stretch every object.) In [0, 0.99].
    eps : float
        OSQP's absolute and relative tolerance; positive.
    max_iter : int
        OSQP's iteration limit per solve; at least 1.
    bound_margin : float
        OSQP is given the bounds drawn this share of the way in toward the uniform
        scaling, so that its iterate, within ``eps`` of them, meets the true ones; in
        [0, 0.9].
    """

    edge_length: float | None = None
    target_vertices: int = 350
    weights: tuple[float, float, float] = (0.1, 0.1, 0.01)
    lam: float = 1.0
    mu: float = 5.0
    gain: float = 60.0
    background_saliency: float = 0.1
    object_stiffness: float = 2000.0
    mesh_reuse: float = 0.03
    rigid_objects: bool = True
    canny: bool = True
    max_anisotropy: float = 1.19
    scale_range: tuple[float, float] = (0.8, 1.25)
    max_rotation: float = 0.05
    max_retarget: float = 1.5
    beta_weight: float = 1.0
    boundary_stiffness: float = 1.0
    protect_margin: float = 0.02
    protect_faces: bool = True
    straight_edges: int = 12
    max_object_anisotropy: float = 1.05
    min_gain: float = 0.05
    eps: float = 1e-3
    bound_margin: float = 0.1
    max_iter: int = 4000

    def __post_init__(self) -> None:
        from .mesh import MeshConfig

        for name in ("lam", "mu", "gain", "beta_weight", "boundary_stiffness", "eps"):
            check_number(self, name, 0.0, math.inf, lo_open=True)
        check_number(self, "background_saliency", 0.0, 1.0)
        if self.edge_length is not None:
            MeshConfig(edge_length=self.edge_length)  # validates it
        check_number(self, "target_vertices", 16, 100_000)
        check_numbers(self, "weights", 3, 0.0, math.inf)
        check_number(self, "object_stiffness", 0.0, math.inf)
        check_number(self, "mesh_reuse", 0.0, 1.0)
        check_number(self, "max_anisotropy", 1.0, 2.0, lo_open=True)
        check_number(self, "max_object_anisotropy", 1.0, 2.0)
        check_numbers(self, "scale_range", 2, 0.0, math.inf)
        lo, hi = self.scale_range
        if not 0.0 < lo < 1.0 < hi:
            raise ValueError(f"scale_range must be (lo, hi) with 0 < lo < 1 < hi, got {self.scale_range}")
        for name, hi_ in (("max_rotation", 0.49), ("protect_margin", 0.49), ("min_gain", 0.99)):
            check_number(self, name, 0.0, hi_)
        check_number(self, "max_retarget", 1.0, 10.0)
        check_number(self, "bound_margin", 0.0, 0.9)
        check_int(self, "straight_edges", 0)
        check_int(self, "max_iter", 1)
        for name in ("rigid_objects", "canny", "protect_faces"):
            check_bool(self, name)
        self.bounds  # noqa: B018 - the limits must leave room around the identity

    @property
    def bounds(self):
        """The linear bounds (:class:`engine.warp_system.Bounds`) on each triangle's
        Jacobian that these limits imply, keeping I_S's aspect."""
        from .warp_system import Bounds

        return Bounds.of(self.max_anisotropy, self.scale_range, self.max_rotation)

    def edge_for(self, width: float, height: float) -> float:
        """The mesh edge length for an I_S of this size."""
        if self.edge_length is not None:
            return float(self.edge_length)
        # a regular triangle mesh has one vertex per (√3/2)·L² of area
        L = math.sqrt(width * height / (0.866 * self.target_vertices))
        return float(min(max(L, 6.0), 120.0))


# ----------------------------------------------------------------------------------
# The viewfinder coach
# ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CoachConfig:
    """Parameters of the viewfinder coach (see :mod:`engine.coach`'s description).

    Parameters
    ----------
    reach : float
        The target may reach beyond each side of the frame by this fraction of the
        frame's width (left, right) and height (top, bottom): at most a zoom out of
        ``1 + 2·reach``. In [0, 2].
    max_zoom : float
        The target is at least ``1 / max_zoom`` of the frame's width: a zoom in of at
        most this per hint. In [1, 10].
    keep_margin : float
        The target keeps every object this fraction of its own width clear of its
        edges; in [0, 0.2].
    area_doubt : float
        How much too large a detected object's area may be (its outline is traced on a
        coarse segmentation). E_sz jumps where an object's share of the window crosses
        the middle of two size peaks (a *size plane*); a target on such a plane is kept
        on its good side by this much of the area (``plane_margin`` of
        :class:`CropConfig`), and the frame and the target are scored by their energy
        averaged over the areas from the detected one down to this much less. In
        [0, 0.5].
    area_samples : int
        How many areas that average takes, evenly spread (both ends included); at least
        2, so that the step in the energy where a plane is crossed is at most half a
        jump.
    good_enter, good_leave : float
        Score at which the state becomes ``'good'``, and under which it stops being so;
        in [0, 100], ``good_leave <= good_enter``.
    energy_floor : float
        ``ε`` of the score, in units of the frame's long side squared; in [0, 1].
    edge_touch : float
        An object this close to a side of the frame (fraction of the frame's width)
        touches it; in [0, 0.2].
    step_back : float
        The zoom out asked when an object touches a side; in [1, 1 + 2·reach].
    searches : int
        When the best window lies on the edge of what was searched, search again
        around it, up to this many searches in all (so that the target is the best of
        its own neighbourhood: a fixed point); at least 1.
    block_frames, block_share : int, float
        A direction (left, right, up, down, zoom in, zoom out) asked on this many frames
        in a row (at least 1), in which the camera moved less than this share (in
        [0, 1]) of what was asked, is *blocked*: the target stops reaching that way (a
        wall behind the photographer, the lens at its widest, the edge of what can be
        framed).
    unblock_move : float
        A camera seen moving a blocked way by this much in one frame (frame widths or
        log zoom) unblocks it; in [0, 1].
    top_k : int
        How many alternative framings each search keeps besides its best, for the
        hysteresis between near-equal framings (:class:`engine.motion.Framing`); at
        least 0.
    cut_frames : int
        A subject touching a side of the frame (``edge_touch``) asks to step back, at
        once; but a frame that is ``'good'`` stays so until this many frames in a row
        have it touching (a detected outline that reaches the side on one frame does not
        break 'good'); at least 1.
    unseen_share : float
        A target with more than this share of its area outside the frame is not final:
        its score is a forecast from the part of the scene that is seen (a subject
        hiding a horizon shows it in two pieces from further back, and E_li reads the
        midpoints of the pieces seen), so a camera brought there looks again. In [0, 1].
    """

    reach: float = 0.25
    max_zoom: float = 1.5
    keep_margin: float = 0.05
    area_doubt: float = 0.08
    area_samples: int = 4
    good_enter: float = 85.0
    good_leave: float = 75.0
    energy_floor: float = 2e-3
    edge_touch: float = 0.01
    step_back: float = 1.2
    searches: int = 3
    block_frames: int = 15
    block_share: float = 0.05
    unblock_move: float = 0.03
    top_k: int = 2
    unseen_share: float = 0.15
    cut_frames: int = 3

    def __post_init__(self) -> None:
        check_number(self, "reach", 0.0, 2.0)
        check_number(self, "unseen_share", 0.0, 1.0)
        check_int(self, "cut_frames", 1)
        check_number(self, "max_zoom", 1.0, 10.0)
        check_number(self, "keep_margin", 0.0, 0.2)
        check_number(self, "area_doubt", 0.0, 0.5)
        check_int(self, "area_samples", 2)
        check_number(self, "good_enter", 0.0, 100.0)
        check_number(self, "good_leave", 0.0, 100.0)
        check_number(self, "energy_floor", 0.0, 1.0)
        check_number(self, "edge_touch", 0.0, 0.2)
        check_number(self, "step_back", 1.0, 1.0 + 2.0 * self.reach)
        check_number(self, "block_share", 0.0, 1.0)
        check_number(self, "unblock_move", 0.0, 1.0)
        check_int(self, "searches", 1)
        check_int(self, "block_frames", 1)
        check_int(self, "top_k", 0)
        if self.good_leave > self.good_enter:
            raise ValueError(f"good_leave ({self.good_leave}) must not exceed good_enter ({self.good_enter})")
