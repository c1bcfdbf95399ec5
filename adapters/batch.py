"""``recompose batch``: placeholder for the issue being built (registers nothing yet)."""

from __future__ import annotations


def add_parser(sub) -> None:
    """Register ``recompose batch`` on the main parser's subparsers."""
