"""Every JSON record the command line writes, built in one place.

The records are contracts (see docs/schema.md): names are stable, fields may be added,
and :data:`SCHEMA` is bumped only for a breaking change. Every record carries it.
"""

from __future__ import annotations

__all__ = ["SCHEMA", "crop_record"]

#: The version of every record's layout; bumped only for a breaking change.
SCHEMA = 1


def crop_record(source: str, elements, result, crop_ms: float) -> dict:
    """The ``recompose crop`` object of one input.

    Parameters
    ----------
    source : str
        The input's path, as given.
    elements : Elements
        What was cropped.
    result : CropResult
    crop_ms : float
        The solver's time, in milliseconds.
    """
    return {
        "schema": SCHEMA,
        "source": source,
        "input": {"width": elements.width, "height": elements.height},
        "crop": result.to_dict(),
        "alternatives": [a.to_dict() for a in result.alternatives],
        "timings_ms": {"crop": crop_ms},
        "ok": result.ok,
        "reason": result.reason,
        "region": None if result.region is None else {"index": list(result.region), **result.assignment},
        "terms": result.terms,
        # which objects (indices into the elements' objects) the window holds whole, and
        # which it leaves wholly out; null for a fallback window
        "objects": None if result.kept is None else {"kept": list(result.kept), "left_out": list(result.left_out)},
    }
