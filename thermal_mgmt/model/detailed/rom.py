"""Reduced-order model of the detailed head: Galerkin projection on a rational-Krylov basis.

The full system is C dT/dt = -(K + sum_g gamma_g D_g) T + sum_g gamma_g T_g a_g, linear in T with
the group conductances gamma_g(t) and source temperatures T_g(t) as inputs. The basis spans the
responses (K + sum_g gamma_g D_g + sigma C)^-1 b at sampled flows and operating points for a
range of shifts sigma (steady state to 10 ms transients), one b per source (chamber gas, exhaust
gas, each water segment) and b = C x the steady fields of the other sampled flows (flow jumps),
plus the uniform field (so the global energy balance is kept exactly). Columns are
C-orthonormalised and kept above `solver.rom_tolerance` x the largest singular value. Projected,
every matrix group (same h-scale and half-cell resistance) becomes one small dense matrix, so a
step costs a dense r x r solve and is exact Galerkin for any flow, load and water temperature.
The full model stays the reference: the error is measured (docs/detailed_model.md,
test/test_detailed_numerics.py).
"""

import hashlib
import os
import pathlib

import numpy as np
from numba import njit
from scipy import sparse
from scipy.sparse.linalg import splu

from thermal_mgmt.model.detailed.assemble import GAS

BASIS_FLOWS_KG_S = (0.25, 1.0, 4.5)
BASIS_POINTS = ((8000.0, True), (6000.0, False))
BASIS_SHIFTS_1_S = (0.0, 0.03, 0.3, 3.0, 30.0)
FILM_ITERATIONS = 2  # steady solves per basis case for its walls' film temperatures


@njit(cache=True, fastmath=True)
def _finish_four(a, row, j, s0, s1, s2, s3):
    """L[row, j:j+4] from the partial sums s of a[row, j + q] - L[row, :j] . L[j + q, :j]."""
    l0 = s0 / a[j, j]
    l1 = (s1 - l0 * a[j + 1, j]) / a[j + 1, j + 1]
    l2 = (s2 - l0 * a[j + 2, j] - l1 * a[j + 2, j + 1]) / a[j + 2, j + 2]
    l3 = (s3 - l0 * a[j + 3, j] - l1 * a[j + 3, j + 1] - l2 * a[j + 3, j + 2]) / a[j + 3, j + 3]
    a[row, j], a[row, j + 1], a[row, j + 2], a[row, j + 3] = l0, l1, l2, l3


@njit(cache=True, fastmath=True)
def _cholesky(a):
    """Lower Cholesky factor of the SPD `a` (lower half read) in place, two rows at a time.

    Row-oriented: every inner loop runs along contiguous rows, and two rows of L against four
    earlier rows share their loads (6 loads for 8 multiply-adds).
    """
    r = a.shape[0]
    for i in range(0, r, 2):
        i1 = min(i + 1, r - 1)
        j = 0
        while j + 4 <= i:
            s0, s1, s2, s3 = a[i, j], a[i, j + 1], a[i, j + 2], a[i, j + 3]
            t0, t1, t2, t3 = a[i1, j], a[i1, j + 1], a[i1, j + 2], a[i1, j + 3]
            for k in range(j):
                u, v = a[i, k], a[i1, k]
                b0, b1, b2, b3 = a[j, k], a[j + 1, k], a[j + 2, k], a[j + 3, k]
                s0 -= u * b0
                s1 -= u * b1
                s2 -= u * b2
                s3 -= u * b3
                t0 -= v * b0
                t1 -= v * b1
                t2 -= v * b2
                t3 -= v * b3
            _finish_four(a, i, j, s0, s1, s2, s3)
            _finish_four(a, i1, j, t0, t1, t2, t3)
            j += 4
        for row in range(i, i1 + 1):
            for col in range(j, row + 1):
                s = a[row, col]
                for k in range(col):
                    s -= a[row, k] * a[col, k]
                a[row, col] = np.sqrt(s) if col == row else s / a[col, col]


@njit(cache=True, fastmath=True)
def _cholesky_solve(factor, x):
    """Overwrite x with (L L^T)^-1 x, L the lower `factor`; both sweeps along rows of L."""
    r = x.size
    for i in range(r):
        s = x[i]
        for k in range(i):
            s -= factor[i, k] * x[k]
        x[i] = s / factor[i, i]
    for i in range(r - 1, -1, -1):
        x[i] /= factor[i, i]
        xi = x[i]
        for k in range(i):
            x[k] -= factor[i, k] * xi


# The products and solves here are compiled loops of our own, not numpy's BLAS: a threaded BLAS
# sums in an order that depends on its thread count, and the graph's plant runs with one thread
# (launcher) while offline tools run with one per core, so the lock-step graph and `simulate`
# would start from states a few ulp apart and a closed loop grows that. And every sum has a loop
# that stores nothing: LLVM guards a vectorised sum in a loop that stores by a run-time overlap
# check (its range widened past an array's end by numba's negative-index wrap), whose scalar
# fallback adds in another order, so a step's last bits would depend on where the allocator put
# its arrays (test_reduced_step_does_not_depend_on_where_its_arrays_lie).
@njit(cache=True, fastmath=True)
def _apply(matrix, x):
    """The product matrix @ x in plain loops on one thread."""
    out = np.empty(matrix.shape[0])
    for i in range(out.size):
        s = 0.0
        for j in range(x.size):
            s += matrix[i, j] * x[j]
        out[i] = s
    return out


@njit(cache=True, fastmath=True)
def _assemble_half(base, gm, mats, half):
    """Fill and return `half`: (base + sum_g gm_g mats_g) / 2, packed, four groups per pass."""
    for p in range(half.size):
        half[p] = 0.5 * base[p]
    g = 0
    while g < gm.size:
        if g + 4 <= gm.size:
            c0, c1, c2, c3 = 0.5 * gm[g], 0.5 * gm[g + 1], 0.5 * gm[g + 2], 0.5 * gm[g + 3]
            m0, m1, m2, m3 = mats[g], mats[g + 1], mats[g + 2], mats[g + 3]
            for p in range(half.size):
                half[p] += c0 * m0[p] + c1 * m1[p] + c2 * m2[p] + c3 * m3[p]
            g += 4
        else:
            c, m = 0.5 * gm[g], mats[g]
            for p in range(half.size):
                half[p] += c * m[p]
            g += 1
    return half


@njit(cache=True, fastmath=True)
def _reduced_step(state, gm, weight, base, mats, vecs, positions, inv_dt, half, a, applied):
    """One Crank-Nicolson step: (new state, position temperatures, mid-state a_g . T).

    `base` and `mats` hold packed lower triangles (row by row): the assembly streams them once,
    contiguously. (I/dt + A/2) x_new = (I/dt - A/2) x + b with A symmetric, solved by Cholesky.
    Plain loops on one thread: a multithreaded BLAS on a loaded machine costs more than it
    saves at this size. `half`, `a`, `applied`: work arrays (packed A/2, r x r, r).
    """
    r = state.size
    _assemble_half(base, gm, mats, half)
    # Unpack A/2 into the lower half of `a` and apply it to the state on the way (the row's sum
    # in a loop of its own, see `_apply`).
    applied[:] = 0.0
    p = 0
    for i in range(r):
        s = 0.0
        for j in range(i):
            s += half[p + j] * state[j]
        xi = state[i]
        for j in range(i):
            v = half[p + j]
            a[i, j] = v
            applied[j] += v * xi
        a[i, i] = half[p + i] + inv_dt
        applied[i] += s + half[p + i] * xi
        p += i + 1
    x = state * inv_dt - applied
    for g in range(weight.size):
        w = weight[g]
        for i in range(r):
            x[i] += w * vecs[g, i]
    _cholesky(a)
    _cholesky_solve(a, x)
    return x, _apply(positions, x), _apply(vecs, 0.5 * (state + x))


@njit(cache=True, fastmath=True)
def _spd_solve(a, b):
    """The x of a x = b, `a` SPD (lower half read, not changed): Cholesky on one thread."""
    factor = a.copy()
    _cholesky(factor)
    x = b.copy()
    _cholesky_solve(factor, x)
    return x


class ReducedModel:
    """Steps of the projected system; its state is the r reduced coordinates."""

    def __init__(self, basis, conduction_r, mats, matrix_group, vecs, positions_r, energy_r):
        self.basis = basis  # (cells x r), C-orthonormal columns
        self._base = conduction_r  # Phi^T K Phi
        self._mats = mats  # (matrix groups x r x r)
        # The step's copies: lower triangles packed row by row, half the bytes it streams.
        self._lower = np.tril_indices(self.rank)
        self._base_packed = np.ascontiguousarray(conduction_r[self._lower])
        self._mats_packed = np.ascontiguousarray(mats[(slice(None), *self._lower)])
        # the step's work arrays: packed A/2, the matrix it factors, A/2 T_k
        self._work = (np.empty(self._base_packed.size), np.empty((self.rank, self.rank)),
                      np.empty(self.rank))
        self._matrix_group = matrix_group  # face group -> matrix group
        self._vecs = vecs  # (face groups x r): Phi^T a_g
        self._positions = positions_r  # (positions x r)
        self._energy = energy_r  # Phi^T C 1
        self.iterations = 0

    @property
    def rank(self):
        """Number of basis vectors."""
        return self.basis.shape[1]

    def reset(self, temperature_k):
        """Reduced coordinates of a uniform field (exact: the uniform field is in the basis)."""
        return self._energy * float(temperature_k)

    def advance(self, state, gamma, source_k, dt_s):
        """One Crank-Nicolson step.

        Returns (new state, its position temperatures, a_g . T per face group at the step's
        mid-state (T_k + T_{k+1}) / 2).
        """
        gm = np.empty(self._mats.shape[0])
        gm[self._matrix_group] = gamma  # every face group of a matrix group has the same gamma
        return _reduced_step(
            state,
            gm,
            gamma * source_k,
            self._base_packed,
            self._mats_packed,
            self._vecs,
            self._positions,
            1.0 / dt_s,
            *self._work,
        )

    def steady(self, gamma, gamma_source):
        """Reduced steady state for (lap-mean) gamma and gamma x source per face group."""
        gm = np.empty(self._mats.shape[0])
        gm[self._matrix_group] = gamma
        half = np.zeros((self.rank, self.rank))   # A/2, the step's assembly
        half[self._lower] = _assemble_half(self._base_packed, gm, self._mats_packed,
                                           np.empty(self._base_packed.size))
        gamma_source = np.asarray(gamma_source, dtype=float)
        return _spd_solve(half, 0.5 * _apply(np.ascontiguousarray(self._vecs.T), gamma_source))

    def outputs(self, state):
        """(position temperatures, a_g . T per face group)."""
        return _apply(self._positions, state), _apply(self._vecs, state)

    def stored_j(self, state):
        """Sum C_i T_i (J)."""
        return float(_apply(self._energy[None, :], state)[0])

    def field(self, state):
        """The full cell temperature field of a reduced state."""
        return self.basis @ state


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


def _cache_path(key):
    root = pathlib.Path(os.environ.get('XDG_CACHE_HOME', pathlib.Path.home() / '.cache'))
    return root / 'thermal_mgmt' / f'rom-{key}.npz'


def _basis_modules():
    """The source files of the modules the basis follows from.

    This one (the sampling, the projection) and the boundary conditions' (the basis is built
    from their responses).
    """
    here = pathlib.Path(__file__).resolve().parent    # by path: rom imports no plant module
    return tuple(here / name for name in ('rom.py', 'water.py', 'passages.py', 'plant.py')) + (
        here.parent / 'combustion.py',)


def _system_digest(system):
    """A hash of the assembled system's arrays and of the basis modules' source.

    The key is the content: the arrays follow the geometry and assembly code, the source the
    sampling and the boundary conditions, so an edit of either makes a new entry (no version
    number to bump by hand).
    """
    digest = hashlib.sha256()
    for path in _basis_modules():
        digest.update(path.read_bytes())
    for array in (
        system.capacity_j_k,
        system.conduction.indptr,
        system.conduction.indices,
        system.conduction.data,
        system.group_kind,
        system.group_source,
        system.group_scale,
        system.group_resistance,
        system.group_region,
        system.group_passage,
        system.group_area.indptr,
        system.group_area.indices,
        system.group_area.data,
        system.positions.indptr,
        system.positions.indices,
        system.positions.data,
    ):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def reduced_model(system, boundary, params, config, cache=True):
    """The ReducedModel of a plant, from the on-disk cache when the inputs match."""
    text = repr(
        (
            _system_digest(system),
            params.geometry,
            params.mesh,
            params.materials,
            params.gas,
            params.water,
            params.mass,
            params.solver['rom_tolerance'],
            config.engine,
            config.combustion,
            GAS,
        )
    )
    key = hashlib.sha256(text.encode()).hexdigest()[:20]
    path = _cache_path(key)
    if cache and path.is_file():
        try:
            with np.load(path) as data:
                return ReducedModel(
                    *(
                        data[name]
                        for name in (
                            'basis',
                            'k_r',
                            'mats',
                            'matrix_group',
                            'vecs',
                            'positions_r',
                            'energy_r',
                        )
                    )
                )
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache entry is rebuilt below
    model = build(system, boundary, params.solver['rom_tolerance'])
    if cache:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f'.{os.getpid()}.tmp.npz')
            np.savez(
                tmp,
                basis=model.basis,
                k_r=model._base,
                mats=model._mats,
                matrix_group=model._matrix_group,
                vecs=model._vecs,
                positions_r=model._positions,
                energy_r=model._energy,
            )
            os.replace(tmp, path)
        except OSError:
            pass  # no cache directory: build again next time
    return model
