"""Finite-volume system of the labelled grid: capacities, conduction, boundary faces, positions.

Unknowns are the solid cells' temperatures. Between two solid cells the conductance is
A / (d1/k1 + d2/k2) (half-widths d, conductivities k: harmonic, exact for layered materials;
in the valve-disc layer each half cell's d/k comes from its material sub-samples, cut cells).
A face between a solid cell and a gas or water void carries G = A / (1/h + d/k): the film and the
half cell in series, so the cell centre sees the surface through its own conduction path. All
other faces (outside, intake ports) are adiabatic.

Boundary faces are grouped by (kind, source, h-scale, d/k): within a group the conductance per
area is one number at every step, so the reduced model needs one matrix per group, exactly.
Gas groups scale with <alpha_c>(n, load) x their region factor; water groups with their
passage's h from Nu(Re, Pr) (`water`), x the jets' enhancement on the jacket floor over the deck.
"""

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from thermal_mgmt.model.detailed import geometry as geo
from thermal_mgmt.model.detailed.passages import build_passages, in_bridge
from thermal_mgmt.model.detailed.water import BLOCK, BRIDGE, HEAD

REGIONS = ('deck', 'valves_seats', 'exhaust_ports', 'liners')
GAS, WATER = 0, 1
CHAMBER_GAS, EXHAUST_GAS = 0, 1


@dataclass
class System:
    """C dT/dt = -K T + sum over faces G_f (T_f - T_cell): matrices and face groups."""

    capacity_j_k: np.ndarray  # per cell
    conduction: sparse.csr_matrix  # K (symmetric, zero row sums)
    group_kind: np.ndarray  # GAS or WATER
    group_source: np.ndarray  # gas: CHAMBER_GAS / EXHAUST_GAS; water: segment index
    group_scale: np.ndarray  # gas: region factor; water: alpha_ref W/(m^2 K)
    group_resistance: np.ndarray  # d/k of the half cell, m^2 K / W
    group_region: np.ndarray  # gas: index in REGIONS; water: -1
    group_passage: np.ndarray  # water: its branch (water.HEAD, BRIDGE, BLOCK); gas: -1
    group_area: sparse.csr_matrix  # (groups x cells): face area of each group at each cell
    positions: sparse.csr_matrix  # (positions x cells): interpolation weights
    position_names: tuple
    segment_names: tuple  # water segments: jacket_cylinder, jacket-major order
    cell_volume_m3: np.ndarray
    material: np.ndarray  # solid label per cell
    passages: object = None  # passages.Passages
    attached_j_k: float = 0.0  # heat capacity attached to roof and liner cells (`_attach`)

    @property
    def cells(self):
        """Number of unknowns."""
        return self.capacity_j_k.size


def _cell_properties(grid, materials):
    """Per cell: rho c, the label's k, the valve/seat area share, half-cell resistances per axis.

    rho c in J/(m^3 K); the resistances (m^2 K / W) of the lower and upper half-cell per axis.
    A cell is its label's material, except in the valve-disc layer (`Grid.disc_samples`): there
    rho c is the sub-samples' mean, the resistance along z the half-width over their mean k
    (the materials are layers across z: in parallel), and along x (y) of each half-cell the
    sub-sample rows along x (y) in series, the rows side by side in parallel. Both are exact for
    material edges on a grid line; across an edge inside a cell they converge with the samples.
    """
    labels = grid.labels
    k_of = np.zeros(geo.FIRST_SOLID + len(geo.SOLIDS))
    rho_c_of = np.zeros_like(k_of)
    for i, name in enumerate(geo.SOLIDS):
        m = materials[name]
        k_of[geo.FIRST_SOLID + i] = m.conductivity_w_m_k
        rho_c_of[geo.FIRST_SOLID + i] = m.density_kg_m3 * m.heat_capacity_j_kg_k
    k_cell, rho_c = k_of[labels], rho_c_of[labels]
    valve_like = ((labels == geo.VALVE) | (labels == geo.SEAT)).astype(float)
    half = [np.expand_dims(0.5 * grid.widths(a), tuple(b for b in range(3) if b != a))
            for a in range(3)]
    # k per axis of the lower and the upper half-cell
    k_half = [[k_cell.copy(), k_cell.copy()] for _ in range(3)]
    if grid.disc_samples is not None and grid.disc_layers.size:
        samples = grid.disc_samples  # (nx, ny, S, S): x sub-index, then y
        k_s = k_of[samples]
        s = samples.shape[2] // 2
        layer = np.zeros(labels.shape, dtype=bool)
        layer[:, :, grid.disc_layers] = True
        layer &= labels >= geo.FIRST_SOLID

        def put(target, column_values):  # (nx, ny) values into the layer's cells
            target[layer] = np.broadcast_to(column_values[:, :, None], labels.shape)[layer]

        put(rho_c, rho_c_of[samples].mean(axis=(2, 3)))
        put(valve_like, ((samples == geo.VALVE) | (samples == geo.SEAT)).mean(axis=(2, 3)))
        for side in (0, 1):
            put(k_half[2][side], k_s.mean(axis=(2, 3)))
        halves = {0: (k_s[:, :, :s, :], k_s[:, :, s:, :]), 1: (k_s[:, :, :, :s], k_s[:, :, :, s:])}
        for axis, blocks in halves.items():
            for side, block in enumerate(blocks):
                rows = 1.0 / (1.0 / block).mean(axis=2 + axis)  # a row of samples in series
                put(k_half[axis][side], rows.mean(axis=2))  # the rows in parallel
    with np.errstate(divide='ignore'):
        resistance = [[half[a] / k_half[a][side] for side in (0, 1)] for a in range(3)]
    return rho_c, k_cell, valve_like, resistance


def _wet_planes(grid):
    """[(z-face index, band cell above it?, wetted share (nx, ny))]: the jacket's floor, ceiling.

    On these two planes a face's water area is its area times the band cell's wetted share
    (`Grid.wet_fraction`) whatever the band cell's label, so the water edge at the floor and the
    ceiling sits where the walls are, not where a cell centre falls; a solid band cell keeps the
    rest of the face for conduction. Elsewhere a face is wet by its labels.
    """
    if grid.wet_fraction is None:
        return []
    floor, ceiling = grid.wet_layers
    return [(floor - 1, True, grid.wet_fraction[:, :, 0]),
            (ceiling, False, grid.wet_fraction[:, :, 1])]


def _face_conductances(grid, index, resistance):
    """Solid-solid conductances along every axis: (rows, cols, values)."""
    rows, cols, vals = [], [], []
    dry = np.ones((grid.shape[0], grid.shape[1], grid.shape[2] - 1))
    for plane, _, share in _wet_planes(grid):
        dry[:, :, plane] = 1.0 - share
    widths = [grid.widths(a) for a in range(3)]
    for axis in range(3):
        other = [a for a in range(3) if a != axis]
        area = np.expand_dims(np.multiply.outer(widths[other[0]], widths[other[1]]), axis)
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        i_lo, i_hi = index[tuple(lo)], index[tuple(hi)]
        both = (i_lo >= 0) & (i_hi >= 0)
        # the upper half of the lower cell and the lower half of the upper cell, in series
        r = resistance[axis][1][tuple(lo)] + resistance[axis][0][tuple(hi)]
        g = np.broadcast_to(area, both.shape)[both] / r[both]
        if axis == 2:
            g = g * dry[both]
        rows.append(i_lo[both])
        cols.append(i_hi[both])
        vals.append(g)
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def _boundary_faces(grid, index, k_cell, valve_like, params):
    """Every solid-void face: (cell, area, d/k, kind, source, scale, region)."""
    gas, water = params.gas, params.water
    n_cyl = params.geometry['cylinders']
    widths = [grid.widths(a) for a in range(3)]
    labels = grid.labels
    out = []
    for axis in range(3):
        other = [a for a in range(3) if a != axis]
        area = np.expand_dims(np.multiply.outer(widths[other[0]], widths[other[1]]), axis)
        for solid_lo in (True, False):
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[axis], hi[axis] = slice(0, -1), slice(1, None)
            s_sl, v_sl = (lo, hi) if solid_lo else (hi, lo)
            cell = index[tuple(s_sl)]
            void = labels[tuple(v_sl)]
            solid = labels[tuple(s_sl)]
            half = 0.5 * widths[axis][:-1] if solid_lo else 0.5 * widths[axis][1:]
            half = np.broadcast_to(
                np.expand_dims(half, tuple(a for a in range(3) if a != axis)), cell.shape
            )
            a = np.broadcast_to(area, cell.shape)
            k = k_cell[tuple(s_sl)]
            cyl = grid.cylinder[tuple(v_sl)]
            face = cell >= 0
            share = valve_like[tuple(s_sl)]
            chamber = face & (void == geo.CHAMBER)
            exhaust = face & (void == geo.EXHAUST_PORT)
            # a face's valve/seat share goes to the valves_seats region, the rest to the label's
            for mask, source in ((chamber, CHAMBER_GAS), (exhaust, EXHAUST_GAS)):
                for part in (True, False):
                    part_area = a * (share if part else 1.0 - share)
                    sel = mask & (part_area > 0.0)
                    region = np.full(sel.sum(), 1)
                    if not part:
                        region = np.where(solid[sel] == geo.LINER, 3, 0)
                        if source == EXHAUST_GAS:
                            region = np.full(sel.sum(), 2)
                    factor = np.array([
                        gas['deck_htc_factor'],
                        gas['valve_htc_factor'],
                        gas['exhaust_htc_factor'],
                        gas['liner_htc_factor'] * gas['liner_exposure_fraction'],
                    ])[region]
                    if source == EXHAUST_GAS and part:  # valve backs and seats in the port
                        factor = np.full(
                            sel.sum(), gas['exhaust_htc_factor'] * gas['valve_htc_factor']
                        )
                    out.append(
                        (
                            cell[sel],
                            part_area[sel],
                            half[sel] / k[sel],
                            np.full(sel.sum(), GAS),
                            np.full(sel.sum(), source),
                            factor,
                            region,
                            cyl[sel],
                            np.full(sel.sum(), -1),
                        )
                    )
            wet = np.ones(cell.shape)
            for plane, band_above, share in _wet_planes(grid) if axis == 2 else ():
                if band_above != solid_lo:
                    continue  # the band cell is on the solid side of this pass
                # the face's wetted share, also where the band cell is solid (a wall's edge)
                wet[:, :, plane] = share
                wall = np.zeros(cell.shape, dtype=bool)
                wall[:, :, plane] = (void[:, :, plane] >= geo.FIRST_SOLID) & (share > 0.0)
                void = np.where(wall, geo.HEAD_JACKET, void)
            centre = _face_centres(grid, axis, solid_lo, cell.shape)
            bridge = in_bridge(params.geometry, *centre)
            # the jacket floor over the deck: the plane between the deck's top cell and the band
            floor = np.zeros(cell.shape, dtype=bool)
            if axis == 2 and solid_lo and grid.wet_layers is not None:
                floor[:, :, grid.wet_layers[0] - 1] = True
            for jacket, label in enumerate((geo.HEAD_JACKET, geo.BLOCK_JACKET)):
                mask = face & (void == label) & (wet > 0.0)
                head = label == geo.HEAD_JACKET
                in_passage = bridge[mask] if head else np.zeros(mask.sum(), dtype=bool)
                passage = np.where(in_passage, BRIDGE, HEAD if head else BLOCK)
                # jets from the gasket's transfer holes reach the floor over the deck, not the
                # port channels' roofs nor the bridge passages
                jets = floor[mask] & ~in_passage if head else np.zeros(mask.sum(), dtype=bool)
                scale = np.where(jets, water['deck_jet_htc_factor'], 1.0)
                out.append(
                    (
                        cell[mask],
                        a[mask] * wet[mask],
                        half[mask] / k[mask],
                        np.full(mask.sum(), WATER),
                        jacket * n_cyl + cyl[mask],
                        scale,
                        np.full(mask.sum(), -1),
                        cyl[mask],
                        passage,
                    )
                )
    return [np.concatenate(column) for column in zip(*out)]


def _face_centres(grid, axis, solid_lo, shape):
    """(x, y, z) m of the faces of one `_boundary_faces` pass (arrays of `shape`)."""
    out = []
    for a in range(3):
        c = grid.edges[a][1:-1] if a == axis else grid.centres(a)
        out.append(np.broadcast_to(np.expand_dims(c, tuple(b for b in range(3) if b != a)),
                                   shape))
    return out


def _attach(grid, params, capacity_cells, solid):
    """Add the attached masses' heat capacity: the head's to its roof, the block's to the liners.

    `mass.head_attached_kg_per_cylinder` (head material) is spread over each cylinder's roof
    cells, `mass.block_attached_kg_per_cylinder` (liner material) over its liners' lowest layer,
    in proportion to the cells' volumes. Returns the capacity added (J/K).
    """
    mass, g = params.mass, params.geometry
    labels = grid.labels
    zc = grid.centres(2)
    volume = np.einsum('i,j,k->ijk', *[grid.widths(a) for a in range(3)])
    roof = (labels == geo.HEAD) & (zc >= g['deck_thickness_m'] + g['jacket_height_m'])[None, None]
    liner = labels == geo.LINER
    lowest = np.zeros_like(liner)
    layers = np.flatnonzero(liner.any(axis=(0, 1)))
    if layers.size:
        lowest[:, :, layers[0]] = True
    added = 0.0
    full = np.zeros(labels.shape)
    for where, key, material in ((roof, 'head_attached_kg_per_cylinder', 'head'),
                                 (liner & lowest, 'block_attached_kg_per_cylinder', 'liner')):
        heat_j_k = mass[key] * params.materials[material].heat_capacity_j_kg_k
        for c in range(g['cylinders']):
            cells = where & (grid.cylinder == c)
            if heat_j_k > 0.0 and cells.any():
                full[cells] += heat_j_k * volume[cells] / volume[cells].sum()
                added += heat_j_k
    capacity_cells += full[solid]
    return added


def _bracket(centres, value):
    """[(cell, weight)]: linear interpolation between the two cell centres around `value`."""
    hi = int(np.searchsorted(centres, value))
    if hi == 0 or hi == centres.size:
        return [(min(hi, centres.size - 1), 1.0)]
    lo = hi - 1
    t = (value - centres[lo]) / (centres[hi] - centres[lo])
    return [(lo, 1.0 - t), (hi, t)]


def _position_weights(grid, index, position):
    """Interpolation weights over solid cells for a position, at its physical point.

    Along the normal: linear through the first two solid cell centres beneath the surface, in
    every column whose first solid cell lies on the surface; in-plane: bilinear between the
    centres of the columns around the point (columns off the surface are left out).
    """
    axis, sign = position.normal_axis, position.normal_sign
    point = np.array(position.surface_point_m, dtype=float)
    tangential = [a for a in range(3) if a != axis]
    centres = grid.centres(axis)
    edges = grid.edges[axis]
    tol = 1e-9 * (edges[-1] - edges[0])
    target = point[axis] + sign * position.depth_m
    # first cell beneath the surface, from the surface inward
    start = np.searchsorted(edges, point[axis] - 1e-12 * sign) - (1 if sign < 0 else 0)
    weights, total = {}, 0.0
    for i, wi in _bracket(grid.centres(tangential[0]), point[tangential[0]]):
        for j, wj in _bracket(grid.centres(tangential[1]), point[tangential[1]]):
            line = [slice(None)] * 3
            line[tangential[0]], line[tangential[1]] = i, j
            idx = index[tuple(line)]
            order = range(start, idx.size) if sign > 0 else range(start, -1, -1)
            solid = [m for m in order if idx[m] >= 0][:2]
            face = edges[solid[0] + (1 if sign < 0 else 0)] if solid else np.inf
            if len(solid) < 2 or abs(face - point[axis]) > tol or wi * wj == 0.0:
                continue
            c0, c1 = centres[solid[0]], centres[solid[1]]
            w1 = (target - c0) / (c1 - c0)
            for m, w in ((solid[0], 1.0 - w1), (solid[1], w1)):
                weights[idx[m]] = weights.get(idx[m], 0.0) + w * wi * wj
            total += wi * wj
    if total == 0.0:
        raise ValueError(f'position {position.name}: no solid beneath {tuple(point)}')
    return {cell: w / total for cell, w in weights.items() if w != 0.0}


def assemble(params, grid=None):
    """The System of a DetailedParams (builds the grid unless given)."""
    grid = grid or geo.build_grid(params)
    labels = grid.labels
    solid = labels >= geo.FIRST_SOLID
    index = np.full(labels.shape, -1, dtype=np.int64)
    index[solid] = np.arange(solid.sum())
    rho_c, k_cell, valve_like, resistance = _cell_properties(grid, params.materials)
    volume = np.einsum('i,j,k->ijk', *[grid.widths(a) for a in range(3)])
    capacity = (rho_c * volume)[solid]
    attached = _attach(grid, params, capacity, solid)
    n = int(solid.sum())

    r, c, g = _face_conductances(grid, index, resistance)
    off = sparse.coo_matrix(
        (np.concatenate([-g, -g]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n)
    ).tocsr()
    conduction = (off - sparse.diags(np.asarray(off.sum(axis=1)).ravel())).tocsr()
    conduction.sum_duplicates()

    cell, area, resist, kind, source, scale, region, cyl, passage = _boundary_faces(
        grid, index, k_cell, valve_like, params
    )
    # Staircase correction: the liners' voxel faces get the analytic cylinder area.
    for cyl_index in range(params.geometry['cylinders']):
        mask = (region == REGIONS.index('liners')) & (cyl == cyl_index) & (kind == GAS)
        if mask.any():
            area[mask] *= grid.liner_area_m2 / area[mask].sum()
    keys = np.stack([kind, source, scale, np.round(resist, 12), region, passage]).T
    unique, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.ravel()
    group_area = sparse.coo_matrix((area, (group, cell)), shape=(unique.shape[0], n)).tocsr()

    rows, cols, vals = [], [], []
    for p, position in enumerate(grid.positions):
        for cell_index, w in _position_weights(grid, index, position).items():
            rows.append(p)
            cols.append(cell_index)
            vals.append(w)
    positions = sparse.coo_matrix((vals, (rows, cols)), shape=(len(grid.positions), n)).tocsr()
    n_cyl = params.geometry['cylinders']
    segments = tuple(f'{jacket}_{c + 1}' for jacket in geo.JACKETS for c in range(n_cyl))
    return System(
        capacity,
        conduction,
        unique[:, 0].astype(int),
        unique[:, 1].astype(int),
        unique[:, 2],
        unique[:, 3],
        unique[:, 4].astype(int),
        unique[:, 5].astype(int),
        group_area,
        positions,
        tuple(p.name for p in grid.positions),
        segments,
        volume[solid],
        labels[solid],
        build_passages(grid, params),
        attached,
    )
