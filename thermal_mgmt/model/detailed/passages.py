"""The coolant passages of the grid: jacket sections per cylinder and the exhaust-bridge passages.

Three passages, one per branch (`water.BRANCHES`): the head jacket, the bridge passages (one per
cylinder, in parallel) and the block jacket. A jacket's cross-section and hydraulic diameter are
the grid's own: the water area of every y-z section along x (the flow runs along the
crankshaft) and its wetted perimeter, D = 4 A / P, averaged over the sections (one h per
branch: the cylinders' sections differ by a tenth, and one h per branch keeps the reduced
model's matrix groups as few as its face groups' h-scales and resistances). A bridge passage is the
cast channel over cylinder c's exhaust-valve bridge (between the two exhaust port shafts' walls,
from the jacket floor up to the exhaust channel's floor, along y across the valve line), fed by
a drilled passage of `water.bridge_diameter_m` from the exhaust-side gallery: its water faces
take the drilling's flow and diameter.
"""

from dataclasses import dataclass

import numpy as np

from thermal_mgmt.model.detailed import geometry as geo
from thermal_mgmt.model.detailed.water import BLOCK, BRIDGE, HEAD


@dataclass(frozen=True)
class Passages:
    """Per passage (branch order): branch id, area m^2, hydraulic diameter m, length m.

    The bridge's area is one drilling's; `segment_volume_m3` is each jacket segment's water.
    """

    branch: np.ndarray
    area_m2: np.ndarray
    diameter_m: np.ndarray
    length_m: np.ndarray
    segment_volume_m3: np.ndarray  # water volume of each segment (head 1..n, block 1..n)

    @property
    def count(self):
        """Number of passages."""
        return self.branch.size


def bridge_half_width_m(g):
    """Half the in-plane gap (m) between the two exhaust port shafts' walls on the valve line."""
    r_shaft = g['port_throat_ratio'] * g['exhaust_valve_diameter_m'] / 2
    return g['valve_offset_x_m'] - r_shaft - g['wall_thickness_m']


def in_bridge(g, x, y, z):
    """Points (m) inside a bridge passage's channel (any cylinder)."""
    dx = geo._from_axis(g, g['cylinder_pitch_m'], x)[1]
    reach = g['exhaust_valve_diameter_m'] / 2 + g['seat_width_m']
    return (
        (np.abs(dx) <= bridge_half_width_m(g))
        & (np.abs(y - g['valve_offset_y_m']) <= reach)
        & (z >= g['deck_thickness_m'])
        & (z < g['port_floor_m'])
    )


def _section(grid, label, columns):
    """Mean water area (m^2) and wetted perimeter (m) of the y-z sections at x indices."""
    wy, wz = grid.widths(1), grid.widths(2)
    areas, perimeters = [], []
    for i in columns:
        water = grid.labels[i] == label
        areas.append((water * np.outer(wy, wz)).sum())
        edge_y = water[1:, :] != water[:-1, :]  # faces normal to y: length dz
        edge_z = water[:, 1:] != water[:, :-1]  # faces normal to z: length dy
        ends = (water[[0, -1], :] * wz).sum() + (water[:, [0, -1]] * wy[:, None]).sum()
        perimeters.append((edge_y * wz[None, :]).sum() + (edge_z * wy[:, None]).sum() + ends)
    return float(np.mean(areas)), float(np.mean(perimeters))


def build_passages(grid, params):
    """The Passages of a grid: jacket sections from the grid, bridge drillings from the config."""
    g, water = params.geometry, params.water
    n = g['cylinders']
    columns = np.flatnonzero(np.isin(grid.cylinder[:, 0, 0], np.arange(n)))
    area, diameter, lengths = [], [], []
    for kind in (HEAD, BRIDGE, BLOCK):
        if kind == BRIDGE:
            d_b = water['bridge_diameter_m']
            area.append(np.pi * d_b ** 2 / 4)
            diameter.append(d_b)
            lengths.append(water['bridge_length_m'])
            continue
        label = geo.HEAD_JACKET if kind == HEAD else geo.BLOCK_JACKET
        a, p = _section(grid, label, columns)
        area.append(a)
        diameter.append(4.0 * a / p if p > 0.0 else 0.0)  # 0: no water there
        lengths.append(n * g['cylinder_pitch_m'])
    volume = np.einsum('i,j,k->ijk', *[grid.widths(a) for a in range(3)])
    segment_volume = [float(volume[(grid.labels == label) & (grid.cylinder == c)].sum())
                      for label in (geo.HEAD_JACKET, geo.BLOCK_JACKET) for c in range(n)]
    return Passages(np.array([HEAD, BRIDGE, BLOCK]), np.array(area), np.array(diameter),
                    np.array(lengths), np.array(segment_volume))


def branch_hydraulics(passages, params):
    """Per branch (water.BRANCHES order): area m^2, diameter m, length m, loss K, parallel."""
    water = params.water
    loss = (water['head_loss_coefficient'], water['bridge_loss_coefficient'],
            water['block_loss_coefficient'])
    parallel = (1.0, float(params.geometry['cylinders']), 1.0)
    return (passages.area_m2, passages.diameter_m, passages.length_m, np.array(loss),
            np.array(parallel))

