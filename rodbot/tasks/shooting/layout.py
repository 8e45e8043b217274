"""Where each unknown and each equation lives in the shooting vectors.

Unknowns (the paper's Table 2; frictionless, so the axial components of
every jump vanish and are eliminated):

- the backbone at the base: internal force n and moment m (6);
- every actuation rod at the base: n (3), and m_x, m_y (2) plus the twist
  angle gamma (1) for a torsion-free start, or m (3) for a clamped one;
- every actuation rod at every intermediate disk: with ``variant="single"``
  the jumps of n and m in the disk's x-y plane (2 + 2), with ``"reset"`` the
  state after the crossing, [gamma, n (3), m (3)] (world frame); then the
  crossing arc length s (1).

Equations, in the order the rods meet them from base to tip: at every
intermediate crossing 5 (single: at the hole, perpendicular to the disk) or
8 (reset: at the hole, with the leaving orientation, axial force and moment
continuous); at a rod's end disk its clamp, 6; at the tip disk its force and
moment balance, 6. Unknowns and equations are scaled (positions by L,
forces by F, moments by F L).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodbot.model.scales import Scales
from rodbot.model.topology import Topology
from rodbot.tasks.shooting.options import Variant

CROSSING_UNKNOWNS: dict[Variant, int] = {"single": 4, "reset": 7}
CROSSING_EQUATIONS: dict[Variant, int] = {"single": 5, "reset": 8}
CLAMP_EQUATIONS = 6


@dataclass(frozen=True)
class RodUnknowns:
    """Unknowns and equations of one actuation rod.

    Attributes
    ----------
    rod : int
        Index of the rod in the topology.
    force, moment : slice
        Base force (3) and base moment: m (3) if clamped, m_x, m_y (2) if its twist is free.
    twist : int or None
        Base twist angle (free twist only).
    crossings : tuple of slice
        Per intermediate crossing k = 1..K-1: its unknowns (4 single, 7 reset).
    arcs : tuple of int
        Per intermediate crossing k = 1..K-1: its arc length s_k / L.
    crossing_equations : tuple of slice
        Per intermediate crossing k = 1..K-1: its equations.
    clamp_equations : slice
        The clamp at the rod's end disk.
    """

    rod: int
    force: slice
    moment: slice
    twist: int | None
    crossings: tuple[slice, ...]
    arcs: tuple[int, ...]
    crossing_equations: tuple[slice, ...]
    clamp_equations: slice


@dataclass(frozen=True)
class ShootingLayout:
    """Unknowns and equations of one robot's shooting system (see the module docstring).

    Attributes
    ----------
    variant : {"single", "reset"}
        The shooting variant the layout is for.
    backbone_force, backbone_moment : slice
        The backbone's base force and moment (3 each).
    rods : tuple of RodUnknowns
        The actuation rods, in topology order (rod 0 is the backbone).
    tip_force, tip_moment : slice
        The equations of the tip disk's force and moment balance.
    size : int
        Number of unknowns, equal to the number of equations.
    scale : numpy.ndarray
        Physical value of one scaled unit of each unknown, shape (size,).
    active : tuple of tuple of int
        Per step from disk d to d + 1: the rods integrated over it (all start at the base).
    """

    variant: Variant
    backbone_force: slice
    backbone_moment: slice
    rods: tuple[RodUnknowns, ...]
    tip_force: slice
    tip_moment: slice
    size: int
    scale: np.ndarray
    active: tuple[tuple[int, ...], ...]

    def of_rod(self, rod: int) -> RodUnknowns:
        """The unknowns of topology rod `rod` (an actuation rod, index >= 1)."""
        return self.rods[rod - 1]


class _Counter:
    """Hands out consecutive index ranges."""

    def __init__(self) -> None:
        self.size = 0

    def take(self, count: int) -> slice:
        block = slice(self.size, self.size + count)
        self.size += count
        return block


def build_layout(topology: Topology, scales: Scales, variant: Variant) -> ShootingLayout:
    """Number the unknowns and equations of `topology`'s shooting system.

    Parameters
    ----------
    topology : Topology
        The robot's rods; rod 0 is a backbone through every disk.
    scales : Scales
        Scales of the unknowns.
    variant : {"single", "reset"}
        Single shooting or shooting reset at every crossing.

    Returns
    -------
    ShootingLayout
    """
    rods = topology.rods
    last = topology.disk_count - 1
    active = tuple(tuple(r for r, rod in enumerate(rods) if rod.disks[-1] > d) for d in range(last))

    # equations, in the order the residual meets them: disk by disk, rod by rod
    equations = _Counter()
    crossing_rows: dict[int, list[slice]] = {r: [] for r in range(1, len(rods))}
    clamp_rows: dict[int, slice] = {}
    for d in range(last):
        disk = d + 1
        for r in active[d][1:]:
            if rods[r].disks[-1] == disk:
                clamp_rows[r] = equations.take(CLAMP_EQUATIONS)
            else:
                crossing_rows[r].append(equations.take(CROSSING_EQUATIONS[variant]))
    tip_force, tip_moment = equations.take(3), equations.take(3)

    unknowns = _Counter()
    backbone_force, backbone_moment = unknowns.take(3), unknowns.take(3)
    block = CROSSING_UNKNOWNS[variant]
    layouts = []
    for r, rod in enumerate(rods[1:], start=1):
        free = rod.start_twist == "free"
        force = unknowns.take(3)
        moment = unknowns.take(2 if free else 3)
        twist = unknowns.take(1).start if free else None
        crossings, arcs = [], []
        for _ in range(1, rod.segment_count):
            crossings.append(unknowns.take(block))
            arcs.append(unknowns.take(1).start)
        layouts.append(RodUnknowns(r, force, moment, twist, tuple(crossings), tuple(arcs),
                                   tuple(crossing_rows[r]), clamp_rows[r]))
    assert unknowns.size == equations.size, "the shooting system must be square"

    scale = np.ones(unknowns.size)
    scale[backbone_force] = scales.force
    scale[backbone_moment] = scales.moment
    # reset: [gamma (rad), n, m]; single: [n_x, n_y, m_x, m_y]
    crossing_scale = np.concatenate([[1.0], np.repeat([scales.force, scales.moment], 3)]) if variant == "reset" \
        else np.repeat([scales.force, scales.moment], 2)
    for lay in layouts:
        scale[lay.force] = scales.force
        scale[lay.moment] = scales.moment
        for c in lay.crossings:
            scale[c] = crossing_scale
        for a in lay.arcs:
            scale[a] = scales.length
    return ShootingLayout(variant, backbone_force, backbone_moment, tuple(layouts), tip_force, tip_moment,
                          unknowns.size, scale, active)
