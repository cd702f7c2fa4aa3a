"""The head as a labelled Cartesian grid, generated from `detailed.geometry` and `detailed.mesh`.

Axes: x along the crankshaft (cylinder c's axis at x_c = (c + 1/2) pitch), y across (intake side
y < 0, exhaust side y > 0), z up from the gas face of the deck (z = 0). Below the deck, the upper
wet liners (the chamber inside, the block jacket outside); above it, the head: deck, water jacket
with the ports passing through it (a wall of solid around every port), roof. Every cell gets a
label: a solid material or a void type. Grid lines are graded from `surface_cell_m` at the gas
face, the liner bore and the port roof to `max_cell_m`, with a line `surface_cell_m` inside each
of these surfaces (the first cell is that thick); refining splits every cell into `refine` equal
parts per direction.

The valve-disc layer (0 <= z < valve_thickness_m: head, valve discs, seat rings) is the one place
where solid materials meet inside a cell: its cells carry `DISC_SAMPLES`^2 in-plane sub-samples
of the material (`Grid.disc_samples`), from which the assembly takes volume-weighted heat
capacities and series/parallel conductivities (a cut-cell material model: a material edge moves
a cell's properties smoothly under refinement instead of flipping its label). Likewise the water
jacket's floor and ceiling layers carry the wetted share of every cell from as many sub-samples
of the analytic walls (`Grid.wet_fraction`), so the assembly wets the deck and the roof where
the water is, not where a cell centre falls.
"""

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

# Void labels (no unknowns) and solid labels (index into SOLIDS + FIRST_SOLID).
OUTSIDE, CHAMBER, EXHAUST_PORT, INTAKE_PORT, HEAD_JACKET, BLOCK_JACKET = range(6)
FIRST_SOLID = 10
SOLIDS = ('head', 'valve', 'seat', 'liner')
HEAD, VALVE, SEAT, LINER = (FIRST_SOLID + i for i in range(len(SOLIDS)))
JACKETS = ('head', 'block')

LINER_POSITION_BELOW_DECK_M = 0.005  # liner-top positions: this far below the deck plane
DISC_SAMPLES = 16  # in-plane sub-samples per cell and direction in the valve-disc layer (even)


@dataclass(frozen=True)
class Position:
    """A measurement position: a point on a surface, the inward normal axis, and its depth."""

    name: str
    surface_point_m: tuple
    normal_axis: int
    normal_sign: int
    depth_m: float


@dataclass
class Grid:
    """Cell faces per axis (m), cell labels (nx, ny, nz), cylinder index of every cell."""

    edges: tuple
    labels: np.ndarray
    cylinder: np.ndarray
    positions: tuple
    liner_area_m2: float  # analytic gas-side liner area per cylinder (staircase correction)
    # Valve-disc layer: its z indices and (nx, ny, S, S) material labels at in-plane sub-samples
    # (x sub-index first); None: every cell is its label's material.
    disc_layers: np.ndarray = None
    disc_samples: np.ndarray = None
    # The jacket's floor and ceiling layers (z indices) and the wetted share of each of their
    # cells, (nx, ny, 2), whatever its label; None: a cell is wet by its label.
    wet_layers: np.ndarray = None
    wet_fraction: np.ndarray = None

    @property
    def shape(self):
        """(nx, ny, nz)."""
        return self.labels.shape

    def centres(self, axis):
        """Cell centres along an axis (m)."""
        e = self.edges[axis]
        return 0.5 * (e[1:] + e[:-1])

    def widths(self, axis):
        """Cell widths along an axis (m)."""
        return np.diff(self.edges[axis])


def _graded(lo, hi, planes, fine, h_max, h_fine, growth=1.35):
    """Grid lines on [lo, hi] through every plane; cells grow from h_fine at `fine` planes."""
    points = sorted({lo, hi, *[p for p in planes if lo < p < hi]})
    merged = [points[0]]
    for p in points[1:]:
        if p - merged[-1] > 0.25 * h_fine:
            merged.append(p)
    merged[-1] = hi
    fine = [f for f in fine if lo - 1e-12 <= f <= hi + 1e-12]
    lines = [merged[0]]
    for a, b in zip(merged, merged[1:]):
        s = np.linspace(a, b, 2001)
        dist = np.min([np.abs(s - f) for f in fine], axis=0) if fine else np.full(s.size, np.inf)
        h = np.minimum(h_max, h_fine + (growth - 1.0) * dist)
        cumulative = np.concatenate(
            [[0.0], np.cumsum(0.5 * (1 / h[1:] + 1 / h[:-1]) * np.diff(s))]
        )
        n = max(1, int(round(cumulative[-1])))
        lines.extend(np.interp(np.arange(1, n + 1) * cumulative[-1] / n, cumulative, s)[:-1])
        lines.append(b)
    return np.array(lines)


def _refine(lines, factor):
    if factor == 1:
        return lines
    parts = [np.linspace(a, b, factor + 1)[:-1] for a, b in zip(lines, lines[1:])]
    return np.concatenate(parts + [lines[-1:]])


def _from_axis(g, pitch, x):
    """(cylinder index, x - that cylinder's axis (m)) at points x (m) along the crankshaft."""
    cylinder = np.clip((x // pitch).astype(int), 0, g['cylinders'] - 1)
    return cylinder, x - (cylinder + 0.5) * pitch


def _disc_material(g, pitch, x, y):
    """Solid label (head, seat, valve) of the valve-disc layer at in-plane points x, y (m)."""
    dx = _from_axis(g, pitch, x)[1]
    out = np.full(np.broadcast(x, y).shape, HEAD, dtype=np.int8)
    for side, diameter in ((1, g['exhaust_valve_diameter_m']), (-1, g['intake_valve_diameter_m'])):
        for sx in (-1, 1):
            rv = np.hypot(dx - sx * g['valve_offset_x_m'], y - side * g['valve_offset_y_m'])
            out[rv < diameter / 2 + g['seat_width_m']] = SEAT
            out[rv < diameter / 2] = VALVE
    return out


def _sub_centres(edges, samples):
    """(cells, samples): centres of `samples` equal parts of every cell."""
    t = (np.arange(samples) + 0.5) / samples
    return edges[:-1, None] + np.diff(edges)[:, None] * t


def _jacket_band(g, z):
    """Heights (m) inside the head water jacket's z range."""
    return (z >= g['deck_thickness_m']) & (z < g['deck_thickness_m'] + g['jacket_height_m'])


def _outer_walls(g, pitch, x, y):
    """Points (m) inside the head's outer walls (in-plane)."""
    w = g['wall_thickness_m']
    return (
        (np.abs(y) > g['head_width_m'] / 2 - w) | (x < w) | (x > g['cylinders'] * pitch - w)
    )


def _ports(g, pitch, x, y, z):
    """At points (m): exhaust gas, intake gas, in-plane distance to the analytic port volumes.

    Each valve's shaft (radius `port_throat_ratio` x valve radius) rises from the valve disc to
    the port roof; each side's channel joins its two shafts between the port floor and roof and
    runs out to its face of the head.
    """
    dx = _from_axis(g, pitch, x)[1]
    ox, oy = g['valve_offset_x_m'], g['valve_offset_y_m']
    shape = np.broadcast(x, y, z).shape
    distance = np.full(shape, np.inf)
    shaft_z = (z >= g['valve_thickness_m']) & (z < g['port_roof_m'])
    channel_z = (z >= g['port_floor_m']) & (z < g['port_roof_m'])
    gas = []
    for side, diameter in ((1, g['exhaust_valve_diameter_m']), (-1, g['intake_valve_diameter_m'])):
        r_shaft = g['port_throat_ratio'] * diameter / 2
        mask = np.zeros(shape, dtype=bool)
        for sx in (-1, 1):
            rv = np.hypot(dx - sx * ox, y - side * oy)
            mask |= shaft_z & (rv < r_shaft)
            distance = np.where(shaft_z, np.minimum(distance, rv - r_shaft), distance)
        mask |= channel_z & (np.abs(dx) < ox) & (side * y >= oy)
        channel = np.hypot(np.maximum(np.abs(dx) - ox, 0.0), np.maximum(oy - side * y, 0.0))
        distance = np.where(channel_z, np.minimum(distance, channel), distance)
        gas.append(mask)
    return gas[0], gas[1], distance


def _jacket_water(g, pitch, x, y, z):
    """Points (m) of the head jacket's water by the analytic walls (no cell rule)."""
    exhaust, intake, distance = _ports(g, pitch, x, y, z)
    return (
        _jacket_band(g, z) & (np.abs(y) <= g['head_width_m'] / 2) & ~exhaust & ~intake
        & (distance >= g['wall_thickness_m']) & ~_outer_walls(g, pitch, x, y)
    )


def build_grid(params):
    """The labelled grid of a DetailedParams."""
    g, mesh = params.geometry, params.mesh
    h_max, h_fine, factor = mesh['max_cell_m'], mesh['surface_cell_m'], mesh['refine']
    n_cyl, pitch = g['cylinders'], g['cylinder_pitch_m']
    radius = g['bore_m'] / 2
    liner_out = radius + g['liner_thickness_m']
    jacket_out = liner_out + g['liner_jacket_width_m']
    half_w = g['head_width_m'] / 2
    deck, top_jacket = g['deck_thickness_m'], g['deck_thickness_m'] + g['jacket_height_m']
    top = top_jacket + g['roof_thickness_m']
    oy = g['valve_offset_y_m']

    # x: uniform, an odd number of cells per pitch so every cylinder axis is a cell centre.
    per_pitch = 2 * int(round(pitch / (2 * h_max))) + 1
    x = np.linspace(0.0, n_cyl * pitch, n_cyl * per_pitch + 1)
    # A plane `surface_cell_m` inside every measured surface: the first cell there is that thick.
    y_planes = [
        s * p
        for s in (-1, 1)
        for p in (radius, radius + h_fine, liner_out, jacket_out, oy,
                  half_w - g['wall_thickness_m'])
    ]
    y = _graded(-half_w, half_w, y_planes, [-radius, radius], h_max, h_fine)
    # The layer between the jacket floor and the port floor is two cells: water under a port wall.
    z_planes = [
        0.0,
        h_fine,
        g['valve_thickness_m'],
        deck,
        0.5 * (deck + g['port_floor_m']),
        g['port_floor_m'],
        g['port_roof_m'],
        g['port_roof_m'] + h_fine,
        top_jacket,
    ]
    z = _graded(-g['liner_length_m'], top, z_planes, [0.0, g['port_roof_m']], h_max, h_fine)
    edges = tuple(_refine(e, factor) for e in (x, y, z))

    xc, yc, zc = (0.5 * (e[1:] + e[:-1]) for e in edges)
    X, Y, Z = np.meshgrid(xc, yc, zc, indexing='ij')
    cylinder, dx = _from_axis(g, pitch, X)
    r = np.hypot(dx, Y)
    labels = np.full(X.shape, OUTSIDE, dtype=np.int8)
    below = Z < 0
    labels[below & (r < jacket_out)] = BLOCK_JACKET
    labels[below & (r < liner_out)] = LINER
    labels[below & (r < radius)] = CHAMBER
    # The neighbour cylinder's liner wins over this one's jacket between the bores.
    for shift in (-1, 1):
        other = np.hypot(X - (cylinder + shift + 0.5) * pitch, Y)
        valid = (cylinder + shift >= 0) & (cylinder + shift < n_cyl)
        labels[below & valid & (other < liner_out) & (labels == BLOCK_JACKET)] = LINER

    head = (Z >= 0) & (np.abs(Y) <= half_w)
    labels[head] = HEAD
    disc = head & (Z < g['valve_thickness_m'])
    labels[disc] = _disc_material(g, pitch, X[disc], Y[disc])
    disc_layers = np.flatnonzero((zc >= 0) & (zc < g['valve_thickness_m']))
    sub_x, sub_y = (_sub_centres(edges[a], DISC_SAMPLES) for a in (0, 1))
    disc_samples = _disc_material(
        g, pitch, sub_x[:, None, :, None], sub_y[None, :, None, :]
    )
    exhaust, intake, port_distance = _ports(g, pitch, X, Y, Z)
    labels[head & exhaust] = EXHAUST_PORT
    labels[head & intake] = INTAKE_PORT
    ports = head & (exhaust | intake)
    # Port walls: in-plane `wall_thickness_m` of solid around the analytic port volumes (the
    # same on every mesh), and at least one coarse cell between port gas and jacket water.
    walls = (
        (port_distance < g['wall_thickness_m'])
        | ndimage.binary_dilation(
            ports, structure=ndimage.generate_binary_structure(3, 1), iterations=factor
        )
    ) & ~ports
    jacket = head & _jacket_band(g, Z) & ~ports & ~walls & ~_outer_walls(g, pitch, X, Y)
    labels[jacket] = HEAD_JACKET
    # Wetted share of the jacket's floor and ceiling cells (sub-samples, analytic walls).
    band = np.flatnonzero(_jacket_band(g, zc))
    wet_layers = band[[0, -1]]
    wet_fraction = np.stack([
        _jacket_water(g, pitch, sub_x[:, None, :, None], sub_y[None, :, None, :], zc[k])
        .mean(axis=(2, 3))
        for k in wet_layers
    ], axis=-1)

    depth = params.positions['depth_m']
    positions = []
    for c in range(n_cyl):
        x_c = (c + 0.5) * pitch
        n = c + 1
        positions += [
            Position(f'indy_{n}', (x_c, oy, 0.0), 2, 1, depth),
            Position(f'intake_deck_{n}', (x_c, -oy, 0.0), 2, 1, depth),
            Position(
                f'exhaust_roof_{n}', (x_c, 0.5 * (oy + half_w), g['port_roof_m']), 2, 1, depth
            ),
            Position(f'liner_top_{n}', (x_c, radius, -LINER_POSITION_BELOW_DECK_M), 1, 1, depth),
        ]
    return Grid(
        edges,
        labels,
        cylinder,
        tuple(positions),
        liner_area_m2=2 * np.pi * radius * g['liner_length_m'],
        disc_layers=disc_layers,
        disc_samples=disc_samples,
        wet_layers=wet_layers,
        wet_fraction=wet_fraction,
    )
