"""The reduced model's basis: rational-Krylov responses of the full system, C-orthonormalised.

The sampling (flows, operating points, shifts) and the projection of rom.py's module docstring;
`build` returns the `ReducedModel`.
"""
import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

from thermal_mgmt.model.detailed.rom import ReducedModel

BASIS_FLOWS_KG_S = (0.25, 1.0, 4.5)
BASIS_POINTS = ((8000.0, True), (6000.0, False))
BASIS_SHIFTS_1_S = (0.0, 0.03, 0.3, 3.0, 30.0)
FILM_ITERATIONS = 2  # steady solves per basis case for its walls' film temperatures


def _factor(matrix):
    """Sparse LU of an SPD matrix: symmetric ordering, diagonal pivots (less fill than COLAMD)."""
    return splu(
        matrix.tocsc(),
        permc_spec='MMD_AT_PLUS_A',
        diag_pivot_thresh=0.0,
        options={'SymmetricMode': True},
    )


def _operating_conductances(system, boundary, flow_kg_s, point):
    """The conductances per group of a basis case: its steady walls' film temperatures.

    The water side's h is taken at the film between the bulk and the wall under each passage
    (`Boundary.conditions`), and the walls of a run are tens of kelvin above the bulk: the bulk's
    h (no walls) is not the conductance a run sees, most at the lowest flow, where the film
    moves the viscosity most. FILM_ITERATIONS steady solves, each taking the walls and the
    water heating of the last, give the operating conductances.
    """
    conduction = system.conduction.tocsc()
    area_t = system.group_area.T.tocsr()
    heat, walls = np.zeros(boundary.n_segments), None
    for _ in range(FILM_ITERATIONS):
        gamma, source = boundary.conditions(flow_kg_s, point[0], point[1], heat, walls)
        field = _factor(conduction + sparse.diags(area_t @ gamma)).solve(
            area_t @ (gamma * source))
        a_dot_t = system.group_area @ field
        walls = boundary.passage_walls(a_dot_t)
        heat = boundary.summary(boundary.heat(gamma, source, a_dot_t))[1]
    return boundary.conditions(flow_kg_s, point[0], point[1], heat, walls)[0]


def _snapshots(system, boundary):
    """Rational-Krylov responses over flows, operating points and shifts.

    Two kinds of right-hand side per flow: every source pattern, and C x the steady fields of the
    other sampled flows at the same operating point. The second are the Laplace transforms of a
    field left by one flow relaxing under another: without them a flow jump between the pump's
    limits (the PID) is not in the span. The operators are those of the walls' film
    temperatures (`_operating_conductances`).
    """
    k = system.conduction.tocsc()
    cap = sparse.diags(system.capacity_j_k)
    area_t = system.group_area.T.tocsr()
    sources = [np.flatnonzero(boundary.source_ids == s) for s in np.unique(boundary.source_ids)]
    cases = {}
    for flow in BASIS_FLOWS_KG_S:
        for point in BASIS_POINTS:
            gamma = _operating_conductances(system, boundary, flow, point)
            base = k + sparse.diags(area_t @ gamma)
            rhs = np.column_stack(
                [
                    area_t @ np.where(np.isin(np.arange(gamma.size), idx), gamma, 0.0)
                    for idx in sources
                ]
            )
            lu = _factor(base)
            cases[flow, point] = (base, rhs, lu, lu.solve(rhs))
    columns = [np.ones((system.cells, 1))]
    for (flow, point), (base, rhs, lu, _) in cases.items():
        others = [cap @ cases[f, point][3] for f in BASIS_FLOWS_KG_S if f != flow]
        rhs = np.column_stack([rhs, *others])
        for shift in BASIS_SHIFTS_1_S:
            solver = lu if shift == 0.0 else _factor(base + shift * cap)
            columns.append(solver.solve(rhs))
    return np.hstack(columns)


def build(system, boundary, tolerance):
    """A ReducedModel of `system` (a few seconds of sparse solves)."""
    snapshots = _snapshots(system, boundary)
    root_c = np.sqrt(system.capacity_j_k)
    weighted = snapshots * root_c[:, None]
    weighted /= np.linalg.norm(weighted, axis=0)
    first = weighted[:, :1]
    rest = weighted[:, 1:] - first @ (first.T @ weighted[:, 1:])
    # Singular vectors from the snapshots' Gram matrix (several times faster than an SVD of the
    # tall matrix); the kept values are >= tolerance x the largest, well above its round-off.
    eigval, eigvec = np.linalg.eigh(rest.T @ rest)
    s = np.sqrt(np.clip(eigval[::-1], 0.0, None))
    keep = s > tolerance * s[0]
    u = rest @ (eigvec[:, ::-1][:, keep] / s[keep])
    basis_w = np.linalg.qr(np.column_stack([first, u]))[0]
    basis = basis_w / root_c[:, None]
    k_r = basis.T @ (system.conduction @ basis)
    area = system.group_area.tocsr()
    # Matrix groups: faces with the same h-scale, resistance and passage share gamma at every
    # step.
    keys = np.stack([system.group_kind, system.group_scale, system.group_resistance,
                     system.group_passage]).T
    unique, matrix_group = np.unique(keys, axis=0, return_inverse=True)
    matrix_group = matrix_group.ravel()
    r = basis.shape[1]
    mats = np.zeros((unique.shape[0], r, r))
    for g in range(area.shape[0]):
        row = area.getrow(g)
        cells, a = row.indices, row.data
        sub = basis[cells]
        mats[matrix_group[g]] += (sub * a[:, None]).T @ sub
    vecs = np.asarray((area @ basis))
    positions_r = np.asarray(system.positions @ basis)
    energy_r = basis.T @ system.capacity_j_k
    return ReducedModel(basis, k_r, mats, matrix_group, vecs, positions_r, energy_r)
