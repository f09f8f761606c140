"""Which side of its marker each OTP label goes: away from the markers near it, in the operator's view.

viser draws a label as a padded text block anchored at a point; its anchor sets which quadrant
of that point the text fills (`"bottom-left"`: the block's bottom-left corner at the point, so
the text lies above and to the right). The static, dynamic and integrated OTP markers are often
a few centimetres apart (the integrated one lies between the other two), and labels that all
point the same way cover each other and the markers.

Each label is put in the quadrant that points away from the other markers, the nearer ones
counting more: `sum_j (p_i - p_j) / |p_i - p_j|^2` over the markers' positions along the view's
right and up axes. Along an axis where that direction is weak (`DEAD_BAND`, a share of its
length) a label keeps its side, so markers jittering about each other do not make the labels
flicker. Two labels never take the same quadrant: the one with the weaker claim to it moves
to the nearest free one (up or down first: labels are wider than tall).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

Quadrant = tuple[int, int]
"""(horizontal, vertical): -1 left / +1 right, -1 below / +1 above the marker."""

QUADRANTS: tuple[Quadrant, ...] = ((-1, 1), (1, 1), (-1, -1), (1, -1))
# A component of the unit away-direction smaller than this keeps the label's side on that axis.
DEAD_BAND = 0.25
# Markers closer than this (m, in the view's plane) coincide: they say nothing about a side.
COINCIDE_M = 1e-4


def away_directions(points: Mapping[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    """Each marker's unit direction away from the others, (0, 0) with no other apart from it.

    Args:
        points: marker -> (right, up) coordinates in metres (positions dotted with the view's axes).
    """
    out: dict[str, tuple[float, float]] = {}
    for k, (x, y) in points.items():
        dx = dy = 0.0
        for j, (xj, yj) in points.items():
            ox, oy = x - xj, y - yj
            d2 = ox * ox + oy * oy
            if j == k or d2 < COINCIDE_M**2:
                continue
            dx, dy = dx + ox / d2, dy + oy / d2
        norm = math.hypot(dx, dy)
        out[k] = (dx / norm, dy / norm) if norm > 0 else (0.0, 0.0)
    return out


def label_quadrants(points: Mapping[str, tuple[float, float]], previous: Mapping[str, Quadrant]) -> dict[str, Quadrant]:
    """The quadrant of each marker's label (see the module docstring); distinct for up to four markers.

    Args:
        points: marker -> (right, up) in metres along the operator's view.
        previous: marker -> the quadrant its label has now (kept along weak axes).
    """
    away = away_directions(points)
    wanted: dict[str, Quadrant] = {}
    for k, (ux, uy) in away.items():
        h0, v0 = previous.get(k, QUADRANTS[0])
        wanted[k] = (
            (1 if ux > 0 else -1) if abs(ux) >= DEAD_BAND else h0,
            (1 if uy > 0 else -1) if abs(uy) >= DEAD_BAND else v0,
        )
    # The strongest claims first: how far along both axes the direction points into its quadrant.
    order = sorted(away, key=lambda k: -(abs(away[k][0]) + abs(away[k][1])))
    taken: dict[Quadrant, str] = {}
    out: dict[str, Quadrant] = {}
    for k in order:
        h, v = wanted[k]
        for q in ((h, v), (h, -v), (-h, v), (-h, -v)):
            if q not in taken:
                taken[q] = k
                out[k] = q
                break
        else:  # more than four markers: share the wanted one
            out[k] = (h, v)
    return out


__all__ = ["COINCIDE_M", "DEAD_BAND", "QUADRANTS", "Quadrant", "away_directions", "label_quadrants"]
