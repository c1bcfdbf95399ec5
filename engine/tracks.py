"""Element identities across the frames of a stream.

:class:`Tracks` gives every object and line a stable integer ``extra["id"]``: after the
camera motion, detected objects are matched to the tracks by box overlap or centroid
distance, lines by angle, offset and midpoint distance (greedy, best pairs first). The
thresholds are :class:`~engine.stream.StreamConfig`'s ``track_*`` fields.

Pure computation: elements in, elements out.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .elements import Elements
from .geometry import box_iou
from .motion import shift_line, shift_object

__all__ = ["Tracks"]


class Tracks:
    """Element identities across frames, and their persistence.

    A new element counts once it has been detected ``track_confirm`` times (right after
    a reset at once); a lost one is still reported, moved with the camera, for
    ``track_hold`` detections, and its id is remembered for ``track_memory``
    detections. This keeps one flickering segment from throwing the crop around.

    Parameters
    ----------
    config : StreamConfig, optional
        Its ``track_*`` fields: persistence (``track_confirm``, ``track_hold``,
        ``track_memory``) and matching (``track_iou``, ``track_distance``,
        ``track_angle_deg``, ``track_offset``, ``track_along``).

    Examples
    --------
    >>> from engine.elements import SalientObject
    >>> el = Elements(100, 80, objects=(SalientObject.from_bbox((10, 10, 30, 30), 1.0),))
    >>> tracks = Tracks()
    >>> [o.extra["id"] for o in tracks.assign(el).objects]
    [0]
    >>> tracks.shift(np.array([2.0, 0.0]))  # the camera moved the content 2 px right
    >>> moved = Elements(100, 80, objects=(SalientObject.from_bbox((12, 10, 32, 30), 1.0),))
    >>> [o.extra["id"] for o in tracks.assign(moved).objects]
    [0]
    """

    def __init__(self, config=None) -> None:
        if config is None:
            from .stream import StreamConfig

            config = StreamConfig()
        self.config = config
        self.confirm, self.hold = config.track_confirm, config.track_hold
        self.memory = max(config.track_memory, config.track_hold)
        self.reset()

    def reset(self) -> None:
        self.next_id = 0
        self.fresh = True
        self.objects: dict[int, dict] = {}  # id -> {el, d (camera motion since), hits, missed}
        self.lines: dict[int, dict] = {}

    def shift(self, d: np.ndarray) -> None:
        """The camera moved the content by ``d`` (frame pixels) since the last frame."""
        for t in (*self.objects.values(), *self.lines.values()):
            t["d"] = t["d"] + d

    def _new(self) -> int:
        self.next_id += 1
        return self.next_id - 1

    @staticmethod
    def _greedy(scores: list[tuple[float, int, int]]) -> dict[int, int]:
        out, used = {}, set()
        for _, i, tid in sorted(scores, key=lambda s: -s[0]):
            if i in out or tid in used:
                continue
            out[i] = tid
            used.add(tid)
        return out

    @staticmethod
    def _angle(ln) -> float:
        return math.atan2(ln.p1[1] - ln.p0[1], ln.p1[0] - ln.p0[0]) % math.pi

    def _match_objects(self, objects, W) -> dict[int, int]:
        min_iou, near = self.config.track_iou, self.config.track_distance
        scores = []
        for i, o in enumerate(objects):
            box, c = np.asarray(o.bbox), np.asarray(o.centroid)
            for tid, t in self.objects.items():
                tbox = np.asarray(t["el"].bbox) + np.tile(t["d"], 2)
                iou = box_iou(box, tbox)
                dist = float(np.hypot(*(c - np.asarray(t["el"].centroid) - t["d"]))) / W
                if iou >= min_iou or dist < near:
                    scores.append((iou + max(0.0, near - dist), i, tid))
        return self._greedy(scores)

    def _match_lines(self, lines, W) -> dict[int, int]:
        cfg = self.config
        max_ang, max_off, max_along = math.radians(cfg.track_angle_deg), cfg.track_offset, cfg.track_along
        scores = []
        for i, ln in enumerate(lines):
            ang = self._angle(ln)
            mid = np.asarray(ln.midpoint)
            for tid, t in self.lines.items():
                q0, q1 = np.asarray(t["el"].p0) + t["d"], np.asarray(t["el"].p1) + t["d"]
                dang = abs(ang - self._angle(t["el"]))
                dang = min(dang, math.pi - dang)
                e = q1 - q0
                n = np.array([-e[1], e[0]]) / max(1e-9, float(np.hypot(*e)))
                off = abs(float((mid - q0) @ n)) / W
                along = float(np.hypot(*(mid - (q0 + q1) / 2))) / W
                if dang < max_ang and off < max_off and along < max_along:
                    scores.append((-(dang / max_ang + off / max_off + along / max_along), i, tid))
        return self._greedy(scores)

    def _update(self, tracks: dict, found, match: dict[int, int]) -> None:
        seen = set()
        for i, e in enumerate(found):
            tid = match.get(i)
            if tid is None:
                tid = self._new()
                tracks[tid] = {"hits": 0}
            t = tracks[tid]
            t.update(el=e, d=np.zeros(2), hits=t["hits"] + 1, missed=0)
            seen.add(tid)
        for tid in list(tracks):
            if tid not in seen:
                tracks[tid]["missed"] += 1
                if tracks[tid]["missed"] > self.memory:
                    del tracks[tid]

    def _live(self, tracks: dict, W, H, shift):
        out = []
        for tid, t in tracks.items():
            if t["missed"] > self.hold or t["hits"] < (1 if t.get("fresh", False) else self.confirm):
                continue
            e = shift(t["el"], t["d"], W, H) if np.any(t["d"]) else t["el"]
            if e is not None:
                out.append(replace(e, extra={**e.extra, "id": tid}))
        return out

    def assign(self, el: Elements) -> Elements:
        """The tracked elements after one detection ``el``."""
        W, H = el.width, el.height
        self._update(self.objects, el.objects, self._match_objects(el.objects, W))
        self._update(self.lines, el.lines, self._match_lines(el.lines, W))
        if self.fresh:  # right after a reset, what is detected counts at once
            for t in (*self.objects.values(), *self.lines.values()):
                t["fresh"] = True
            self.fresh = False
        objects = sorted(self._live(self.objects, W, H, shift_object), key=lambda o: -o.weight)
        lines = sorted(self._live(self.lines, W, H, shift_line), key=lambda ln: -ln.weight)
        return Elements(W, H, objects=tuple(objects), lines=tuple(lines), min_scale=el.min_scale, extra=el.extra)
