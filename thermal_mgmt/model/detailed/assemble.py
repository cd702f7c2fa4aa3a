"""Finite-volume system of the labelled grid: capacities, conduction, boundary faces, positions.

Unknowns are the solid cells' temperatures. Between two solid cells the conductance is
A / (d1/k1 + d2/k2) (half-widths d, conductivities k: harmonic, exact for layered materials).
A face between a solid cell and a gas or water void carries G = A / (1/h + d/k): the film and the
half cell in series, so the cell centre sees the surface through its own conduction path. All
other faces (outside, intake ports) are adiabatic.

Boundary faces are grouped by (kind, source, h-scale, d/k): within a group the conductance per
area is one number at every step, so the reduced model needs one matrix per group, exactly.
Gas groups scale with <alpha_c>(n, load) x their region factor; water groups with
alpha_ref,jacket (m / m_ref)^m.
"""

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from thermal_mgmt.model.detailed import geometry as geo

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
    group_area: sparse.csr_matrix  # (groups x cells): face area of each group at each cell
    positions: sparse.csr_matrix  # (positions x cells): interpolation weights
    position_names: tuple
    segment_names: tuple  # water segments: jacket_cylinder, jacket-major order
    cell_volume_m3: np.ndarray
    material: np.ndarray  # solid label per cell

    @property
    def cells(self):
        """Number of unknowns."""
        return self.capacity_j_k.size


def _face_conductances(grid, index, k_cell):
    """Solid-solid conductances along every axis: (rows, cols, values)."""
    rows, cols, vals = [], [], []
    widths = [grid.widths(a) for a in range(3)]
    for axis in range(3):
        other = [a for a in range(3) if a != axis]
        area = np.multiply.outer(widths[other[0]], widths[other[1]])
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        i_lo, i_hi = index[tuple(lo)], index[tuple(hi)]
        both = (i_lo >= 0) & (i_hi >= 0)
        half = 0.5 * widths[axis]
        d_lo = np.expand_dims(half[:-1], tuple(a for a in range(3) if a != axis))
        d_hi = np.expand_dims(half[1:], tuple(a for a in range(3) if a != axis))
        area_b = np.expand_dims(area, axis)
        k_lo, k_hi = k_cell[tuple(lo)], k_cell[tuple(hi)]
        with np.errstate(divide='ignore', invalid='ignore'):
            g = area_b / (d_lo / k_lo + d_hi / k_hi)
        g = np.broadcast_to(g, both.shape)
        rows.append(i_lo[both])
        cols.append(i_hi[both])
        vals.append(g[both])
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def _boundary_faces(grid, index, k_cell, params):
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
            valve_like = (solid == geo.VALVE) | (solid == geo.SEAT)
            chamber = face & (void == geo.CHAMBER)
            exhaust = face & (void == geo.EXHAUST_PORT)
            for mask, source in ((chamber, CHAMBER_GAS), (exhaust, EXHAUST_GAS)):
                region = np.where(valve_like, 1, np.where(solid == geo.LINER, 3, 0))
                if source == EXHAUST_GAS:
                    region = np.where(valve_like, 1, 2)
                factor = np.select(
                    [region == 0, region == 1, region == 2, region == 3],
                    [
                        gas['deck_htc_factor'],
                        gas['valve_htc_factor'],
                        gas['exhaust_htc_factor'],
                        gas['liner_htc_factor'] * gas['liner_exposure_fraction'],
                    ],
                )
                if source == EXHAUST_GAS:  # valve backs and seats in the port: both factors
                    factor = np.where(
                        valve_like, gas['exhaust_htc_factor'] * gas['valve_htc_factor'], factor
                    )
                out.append(
                    (
                        cell[mask],
                        a[mask],
                        half[mask] / k[mask],
                        np.full(mask.sum(), GAS),
                        np.full(mask.sum(), source),
                        factor[mask],
                        region[mask],
                        cyl[mask],
                    )
                )
            for jacket, label in enumerate((geo.HEAD_JACKET, geo.BLOCK_JACKET)):
                mask = face & (void == label)
                scale = (
                    water['head_reference_htc_w_m2_k']
                    if label == geo.HEAD_JACKET
                    else water['block_reference_htc_w_m2_k']
                )
                scale = np.full(mask.sum(), scale)
                if label == geo.HEAD_JACKET and axis == 2 and solid_lo:
                    scale *= water['deck_floor_htc_factor']  # the jacket floor over the deck
                out.append(
                    (
                        cell[mask],
                        a[mask],
                        half[mask] / k[mask],
                        np.full(mask.sum(), WATER),
                        jacket * n_cyl + cyl[mask],
                        scale,
                        np.full(mask.sum(), -1),
                        cyl[mask],
                    )
                )
    return [np.concatenate(column) for column in zip(*out)]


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
    props = {geo.FIRST_SOLID + i: params.materials[name] for i, name in enumerate(geo.SOLIDS)}
    k_cell = np.zeros(labels.shape)
    rho_c = np.zeros(labels.shape)
    for label, m in props.items():
        k_cell[labels == label] = m.conductivity_w_m_k
        rho_c[labels == label] = m.density_kg_m3 * m.heat_capacity_j_kg_k
    volume = np.einsum('i,j,k->ijk', *[grid.widths(a) for a in range(3)])
    capacity = (rho_c * volume)[solid]
    n = int(solid.sum())

    r, c, g = _face_conductances(grid, index, k_cell)
    off = sparse.coo_matrix(
        (np.concatenate([-g, -g]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n)
    ).tocsr()
    conduction = (off - sparse.diags(np.asarray(off.sum(axis=1)).ravel())).tocsr()
    conduction.sum_duplicates()

    cell, area, resist, kind, source, scale, region, cyl = _boundary_faces(
        grid, index, k_cell, params
    )
    # Staircase correction: the liners' voxel faces get the analytic cylinder area.
    for cyl_index in range(params.geometry['cylinders']):
        mask = (region == REGIONS.index('liners')) & (cyl == cyl_index) & (kind == GAS)
        if mask.any():
            area[mask] *= grid.liner_area_m2 / area[mask].sum()
    keys = np.stack([kind, source, scale, np.round(resist, 12), region]).T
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
        group_area,
        positions,
        tuple(p.name for p in grid.positions),
        segments,
        volume[solid],
        labels[solid],
    )
