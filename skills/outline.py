"""A part's outline as boxes, and what follows from it: where its edge is in the hand, its
mass properties in the hand.

The outline's frame is the insertion edge's (the *edge frame*): origin at the centre of the
tab's insertion edge, x along the edge (the EE's x), y across it, z along the insertion axis
(the EE's z, into the slot), so the part lies at z <= 0. The tab is ``part.width`` x
``part.height``, cut by its notches from the edge; ``part.body`` sits on top of it. The
simulator builds its geoms from these boxes, the Franka backend its load, the clearance check
its distances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skills.cell import Part


@dataclass(frozen=True)
class Piece:
    """One box of the outline, edge frame [m]."""

    name: str
    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    at_edge: bool  # its bottom face is the insertion edge (it gets the edge's round)

    @property
    def volume(self) -> float:
        return 8.0 * self.half[0] * self.half[1] * self.half[2]


def pieces(part: Part, notch_offsets: tuple[float, ...] | None = None) -> list[Piece]:
    """Return the outline's boxes, edge frame: the body, the tab above its deepest notch, and
    the tab's columns between the notches (``notch_offsets``: the notches moved there, for a
    part keyed for another slot).
    """
    half_t = part.thickness / 2
    notches = [
        (off, n.width, n.depth)
        for off, n in zip(
            notch_offsets if notch_offsets is not None else [n.offset for n in part.notches],
            part.notches,
            strict=True,
        )
    ]
    out = []
    top = -part.height
    if part.body is not None:
        b = part.body
        t = (b.thickness or part.thickness) / 2
        out.append(
            Piece(
                "body", (b.offset, 0.0, top - b.height / 2), (b.width / 2, t, b.height / 2), False
            )
        )
    deepest = max(depth for _, _, depth in notches)
    out.append(
        Piece(
            "upper",
            (0.0, 0.0, (top - deepest) / 2),
            (part.width / 2, half_t, (part.height - deepest) / 2),
            False,
        )
    )
    # the columns below the deepest notch's top: split at every notch side
    cuts = sorted(
        {-part.width / 2, part.width / 2} | {o + s * w / 2 for o, w, _ in notches for s in (-1, 1)}
    )
    k = 0
    for x0, x1 in zip(cuts[:-1], cuts[1:], strict=True):
        middle = (x0 + x1) / 2
        inside = [depth for o, w, depth in notches if abs(middle - o) < w / 2]
        bottom = -inside[0] if inside else 0.0  # a notch cuts the column up to its depth
        if bottom <= -deepest + 1e-12:
            continue  # the deepest notch: nothing left below the upper piece
        half = ((x1 - x0) / 2, half_t, (bottom + deepest) / 2)
        out.append(Piece(f"column{k}", (middle, 0.0, (-deepest + bottom) / 2), half, not inside))
        k += 1
    return out


def edge_in_ee(part: Part) -> np.ndarray:
    """Return the edge frame in the EE frame (4x4): the edge's centre is ``grip.along`` back
    along the edge from the tool point and ``tcp_to_edge`` down the tool axis."""
    T = np.eye(4)
    T[:3, 3] = (-part.grip.along, 0.0, part.tcp_to_edge)
    return T


def centre_of_mass_ee(part: Part) -> np.ndarray:
    """Return the part's centre of mass in the EE frame [m]."""
    c = part.center_of_mass
    return edge_in_ee(part)[:3, 3] + np.array([c.along, c.across, -c.above_edge])


def inertia_ee(part: Part) -> np.ndarray:
    """Return the part's 3x3 inertia about its centre of mass, EE axes [kg m^2]: its boxes at
    uniform density, carrying ``part.mass``."""
    boxes = pieces(part)
    total = sum(p.volume for p in boxes)
    com = centre_of_mass_ee(part)
    edge = edge_in_ee(part)[:3, 3]
    inertia = np.zeros((3, 3))
    for p in boxes:
        m = part.mass * p.volume / total
        a, b, c = (2 * h for h in p.half)
        inertia += np.diag([m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)]) / 12
        r = edge + np.array(p.centre) - com
        inertia += m * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    return inertia
