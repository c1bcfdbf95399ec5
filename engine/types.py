"""Result types shared by the engine's stages."""

from __future__ import annotations

from dataclasses import dataclass, field

from .geometry import box_iou

__all__ = ["CropWindow", "CropCandidate", "CropResult"]


@dataclass(frozen=True)
class CropWindow:
    """An axis-aligned crop window in input pixels: top-left ``(x, y)``, size ``w × h``."""

    x: float
    y: float
    w: float
    h: float

    @property
    def xyxy(self) -> tuple[float, float, float, float]:
        return (self.x, self.y, self.x + self.w, self.y + self.h)

    @property
    def center(self) -> tuple[float, float]:
        return (self.x + self.w / 2.0, self.y + self.h / 2.0)

    def iou(self, other: "CropWindow") -> float:
        """Intersection over union with another window (:func:`engine.geometry.box_iou`)."""
        return box_iou(self.xyxy, other.xyxy)

    def to_dict(self) -> dict:
        return {"x": self.x, "y": self.y, "w": self.w, "h": self.h}


@dataclass(frozen=True)
class CropCandidate:
    """The optimum of one partition region Ω_ijk (eq. 6) and its energy E_cr (eq. 5).

    ``region`` is ``(i, j, k)``: the interval of the window centre's x among the sorted
    x-planes, of its y among the y-planes, and of w among the size planes.
    ``assignment`` says, per element, what the region fixes: the power point of each
    object (``'top-left'`` …), the power line of each line and the size peak of each
    object.
    """

    window: CropWindow
    energy: float
    region: tuple[int, int, int]
    assignment: dict = field(default_factory=dict, compare=False)
    kept: tuple[int, ...] | None = None

    def to_dict(self) -> dict:
        out = {**self.window.to_dict(), "energy": self.energy}
        if self.kept is not None:
            out["kept"] = list(self.kept)
        return out


@dataclass(frozen=True)
class CropResult:
    """What the crop operator returns for one frame.

    Attributes
    ----------
    window : CropWindow
        The optimal window (always feasible).
    energy : float
        E_cr of ``window`` (eq. 5), in input pixels squared.
    region : tuple of int or None
        The winning partition region ``(i, j, k)``; None when no QP was solved.
    alternatives : tuple of CropCandidate
        The optima of other regions, ranked by energy, each a distinct framing.
    ok : bool
        False when the constraints could not all be met (a fallback window is given).
    reason : str or None
        Why the result is special: no elements, objects too large, ….
    terms : dict
        The energy split into E_ob, E_li, E_vb, E_sz and E_ex (each weighted) for
        ``window``.
    kept, left_out : tuple of int
        Indices into the elements' objects: those the window holds whole, and those it
        leaves wholly out. None when no search ran (a fallback window).
    stats : dict
        Solver counters: regions, feasible regions, QPs solved, pruned, iterations.
    """

    window: CropWindow
    energy: float
    region: tuple[int, int, int] | None = None
    alternatives: tuple[CropCandidate, ...] = ()
    ok: bool = True
    reason: str | None = None
    assignment: dict = field(default_factory=dict, compare=False)
    terms: dict = field(default_factory=dict, compare=False)
    stats: dict = field(default_factory=dict, compare=False)
    kept: tuple[int, ...] | None = None
    left_out: tuple[int, ...] | None = None

    def to_dict(self) -> dict:
        return {**self.window.to_dict(), "energy": self.energy}
