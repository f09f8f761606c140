"""`handover eval scheduling` (filled in with the scheduler)."""

from __future__ import annotations

import argparse


def add_scheduling_parser(esub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Placeholder until the scheduler lands: registers nothing."""
