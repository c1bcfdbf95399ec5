"""The old name of :mod:`engine.validate` (``adapters.files`` and older callers import it)."""

from .validate import as_bgr8, check_frame, check_int, check_number

__all__ = ["as_bgr8", "check_frame", "check_int", "check_number"]
