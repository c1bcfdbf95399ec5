"""What ``recompose bench`` does with its numbers: the latency plot (``--plot``) and the
side-by-side comparison of two saved reports (``--compare``). Both are described in
docs/schema.md."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import cv2
import numpy as np

from .files import InputError, regular_file

__all__ = ["PLOT_SIZE_WH", "latency_plot", "read_report", "compare_reports"]

#: The size of the ``--plot`` picture, in pixels.
PLOT_SIZE_WH = (1000, 600)
_MAX_REPORT_BYTES = 16 * 2**20

_BG, _INK, _GRID, _BOX, _BUDGET = (250, 250, 250), (40, 40, 40), (220, 220, 220), (200, 130, 40), (40, 40, 220)
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _nice_step(span: float, ticks: int = 8) -> float:
    """A 1, 2 or 5 times a power of ten step giving about ``ticks`` ticks over ``span``.

    Examples
    --------
    >>> _nice_step(40.0), _nice_step(3.0), _nice_step(700.0)
    (5.0, 0.5, 100.0)
    """
    raw = span / ticks
    p = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if raw <= m * p:
            return m * p
    return 10.0 * p


def latency_plot(times_ms: dict[str, list[float]], budget_ms: float, *, title: str = "") -> np.ndarray:
    """A box plot of each stage's latency, with the frame budget as a dashed line.

    Parameters
    ----------
    times_ms : dict of str to list of float
        Per stage, the milliseconds of each timed frame; drawn in this order, top down.
    budget_ms : float
        The frame budget, drawn as a red dashed vertical line.
    title : str, optional

    Returns
    -------
    picture : ndarray of shape (600, 1000, 3), uint8
        BGR. The box spans p25 to p75 with the median as a white bar; the whiskers reach
        p5 and p95; a dot marks p99. The axis runs from 0 to 1.1 times the larger of the
        budget and the slowest p99.

    Examples
    --------
    >>> latency_plot({"crop": [1.0, 2.0, 3.0], "frame": [10.0, 12.0, 30.0]}, 1000 / 30).shape
    (600, 1000, 3)
    """
    W, H = PLOT_SIZE_WH
    img = np.full((H, W, 3), _BG, np.uint8)
    stages = [(name, np.asarray(v, np.float64)) for name, v in times_ms.items() if len(v)]
    stages = [(n, v[np.isfinite(v)]) for n, v in stages]
    stages = [(n, v) for n, v in stages if v.size]
    x0, x1, y0, y1 = 120, W - 30, 50, H - 60  # the plot area
    top = max([budget_ms] + [float(np.percentile(v, 99)) for _, v in stages]) * 1.1
    top = top if top > 0 else 1.0

    def px(ms: float) -> int:
        return int(round(x0 + (x1 - x0) * min(max(ms, 0.0), top) / top))

    step = _nice_step(top)
    t = 0.0
    while t <= top + 1e-9:
        x = px(t)
        cv2.line(img, (x, y0), (x, y1), _GRID, 1)
        label = f"{t:g}"
        (tw, _), _ = cv2.getTextSize(label, _FONT, 0.45, 1)
        cv2.putText(img, label, (x - tw // 2, y1 + 20), _FONT, 0.45, _INK, 1, cv2.LINE_AA)
        t += step
    cv2.rectangle(img, (x0, y0), (x1, y1), _INK, 1)
    cv2.putText(img, "ms per frame", ((x0 + x1) // 2 - 50, H - 15), _FONT, 0.5, _INK, 1, cv2.LINE_AA)
    if title:
        cv2.putText(img, title, (x0, 32), _FONT, 0.55, _INK, 1, cv2.LINE_AA)
    n = max(len(stages), 1)
    row = (y1 - y0) / n
    for k, (name, v) in enumerate(stages):
        cy = int(round(y0 + (k + 0.5) * row))
        half = max(3, int(row * 0.3))
        p5, p25, p50, p75, p95, p99 = (float(np.percentile(v, q)) for q in (5, 25, 50, 75, 95, 99))
        cv2.line(img, (px(p5), cy), (px(p95), cy), _INK, 1, cv2.LINE_AA)
        for q in (p5, p95):
            cv2.line(img, (px(q), cy - half // 2), (px(q), cy + half // 2), _INK, 1)
        cv2.rectangle(img, (px(p25), cy - half), (max(px(p75), px(p25) + 1), cy + half), _BOX, -1)
        cv2.rectangle(img, (px(p25), cy - half), (max(px(p75), px(p25) + 1), cy + half), _INK, 1)
        cv2.line(img, (px(p50), cy - half), (px(p50), cy + half), (255, 255, 255), 2)
        cv2.circle(img, (px(p99), cy), 3, _INK, -1, cv2.LINE_AA)
        (tw, th), _ = cv2.getTextSize(name, _FONT, 0.5, 1)
        cv2.putText(img, name, (x0 - 10 - tw, cy + th // 2), _FONT, 0.5, _INK, 1, cv2.LINE_AA)
    xb = px(budget_ms)
    for y in range(y0, y1, 12):  # dashed
        cv2.line(img, (xb, y), (xb, min(y + 6, y1)), _BUDGET, 2)
    label = f"budget {budget_ms:.1f} ms"
    (tw, _), _ = cv2.getTextSize(label, _FONT, 0.5, 1)
    lx = xb + 6 if xb + 6 + tw <= x1 - 4 else xb - 6 - tw  # beside the line, inside the plot
    cv2.putText(img, label, (lx, y0 + 16), _FONT, 0.5, _BUDGET, 1, cv2.LINE_AA)
    return img


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def read_report(path: str | os.PathLike) -> dict:
    """A saved ``recompose bench --json`` report, checked enough to compare.

    Raises
    ------
    InputError
        One line: missing, unreadable, not JSON, or not a bench report.
    """
    p = Path(path)
    regular_file(p, "a bench report (JSON)", max_bytes=_MAX_REPORT_BYTES)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError(p, "is not text; expected a bench report (JSON)") from None
    except (json.JSONDecodeError, RecursionError, ValueError) as e:
        raise InputError(p, f"is not valid JSON ({str(e).splitlines()[0]})") from None
    except OSError as e:
        raise InputError(p, f"cannot be read ({e.strerror or e})") from None
    stages = data.get("stages_ms") if isinstance(data, dict) else None
    if not isinstance(stages, dict) or not stages:
        raise InputError(p, "is not a bench report: no \"stages_ms\" object (write one with recompose bench --json)")
    for name, s in stages.items():
        if not (isinstance(s, dict) and _is_number(s.get("p50")) and _is_number(s.get("p95"))):
            raise InputError(p, f"stages_ms.{name}: expected an object with numbers p50 and p95")
    return data


def _ratio(a, b) -> float | None:
    if a is None or b is None or not _is_number(a) or not _is_number(b) or a == 0:
        return None
    return b / a


def compare_reports(a: dict, b: dict, *, names: tuple[str, str] = ("A", "B")) -> str:
    """Two bench reports side by side: per stage the p50 and p95 of both and B/A.

    Examples
    --------
    >>> a = {"stages_ms": {"crop": {"p50": 2.0, "p95": 4.0}}, "fps": 50.0}
    >>> b = {"stages_ms": {"crop": {"p50": 1.0, "p95": 5.0}}, "fps": 100.0}
    >>> print(compare_reports(a, b))  # doctest: +NORMALIZE_WHITESPACE
    A: A
    B: B
      stage      A p50    B p50    B/A    A p95    B p95    B/A
      crop        2.00     1.00  0.500     4.00     5.00  1.250
      fps         50.0    100.0  2.000
    """
    sa, sb = a["stages_ms"], b["stages_ms"]
    order = list(sa) + [s for s in sb if s not in sa]

    def cell(v, fmt="8.2f"):
        return f"{v:{fmt}}" if v is not None else f"{'-':>{int(fmt.split('.')[0])}}"

    def about(rep: dict, name: str) -> str:
        st = rep.get("settings") if isinstance(rep.get("settings"), dict) else {}
        bits = [str(st[k]) for k in ("mode", "saliency") if k in st]
        size = st.get("size")
        of = f" of {size[0]}x{size[1]}" if isinstance(size, list) and len(size) == 2 else ""
        if "frames" in st:
            bits.append(f"{st['frames']} frames{of}")
        machine = rep.get("machine") if isinstance(rep.get("machine"), dict) else {}
        if machine.get("platform"):
            bits.append(str(machine["platform"]))
        return f"{name}" + (f" ({', '.join(bits)})" if bits else "")

    lines = [f"A: {about(a, names[0])}", f"B: {about(b, names[1])}",
             f"  {'stage':<10} {'A p50':>8} {'B p50':>8} {'B/A':>6} {'A p95':>8} {'B p95':>8} {'B/A':>6}"]
    for s in order:
        pa, pb = sa.get(s) or {}, sb.get(s) or {}
        a50, b50, a95, b95 = pa.get("p50"), pb.get("p50"), pa.get("p95"), pb.get("p95")
        lines.append(f"  {s:<10} {cell(a50)} {cell(b50)} {cell(_ratio(a50, b50), '6.3f')} "
                     f"{cell(a95)} {cell(b95)} {cell(_ratio(a95, b95), '6.3f')}")
    fa, fb = a.get("fps"), b.get("fps")
    fa = fa if _is_number(fa) else None
    fb = fb if _is_number(fb) else None
    lines.append(f"  {'fps':<10} {cell(fa, '8.1f')} {cell(fb, '8.1f')} {cell(_ratio(fa, fb), '6.3f')}")
    return "\n".join(lines)
