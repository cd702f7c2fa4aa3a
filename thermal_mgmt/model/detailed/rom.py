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
CACHE_VERSION = 7


@njit(cache=True, fastmath=True)
def _cholesky_solve(a, x):
    """Solve a y = x for SPD `a` (its lower half; overwritten by the factor); y in place of x."""
    r = x.size
    for j in range(r):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        d = np.sqrt(d)
        a[j, j] = d
        for i in range(j + 1, r):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s / d
    for i in range(r):
        s = x[i]
        for k in range(i):
            s -= a[i, k] * x[k]
        x[i] = s / a[i, i]
    for i in range(r - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, r):
            s -= a[k, i] * x[k]
        x[i] = s / a[i, i]
    return x


@njit(cache=True, fastmath=True)
def _reduced_step(state, gm, weight, base, mats, vecs, inv_dt):
    """Assemble the (SPD) reduced Crank-Nicolson system and solve it by Cholesky, in place.

    Plain loops on one thread: a multithreaded BLAS on a loaded machine costs more than it saves
    at this size.
    """
    r = state.size
    a = np.empty((r, r))
    for i in range(r):
        for j in range(i + 1):
            a[i, j] = base[i, j]
    for g in range(gm.size):
        c = gm[g]
        m = mats[g]
        for i in range(r):
            for j in range(i + 1):
                a[i, j] += c * m[i, j]
    # Crank-Nicolson: (I/dt + A/2) x_new = (I/dt - A/2) x + b, A symmetric (lower half held).
    x = state * inv_dt
    for i in range(r):
        s = 0.0
        for j in range(i + 1):
            s += a[i, j] * state[j]
        for j in range(i + 1, r):
            s += a[j, i] * state[j]
        x[i] -= 0.5 * s
    for g in range(weight.size):
        w = weight[g]
        for i in range(r):
            x[i] += w * vecs[g, i]
    for i in range(r):
        for j in range(i + 1):
            a[i, j] *= 0.5
        a[i, i] += inv_dt
    return _cholesky_solve(a, x)


# The products and the steady solve below are loops of our own, not numpy's BLAS: a threaded
# BLAS sums in an order that depends on its thread count, and the graph's plant runs with one
# thread (launcher) while offline tools run with one per core, so the lock-step graph and
# `simulate` would start from states a few ulp apart and a closed loop grows that.
@njit(cache=True)
def _matvec(m, x):
    """The product m @ x, each row summed in order."""
    out = np.empty(m.shape[0])
    for i in range(m.shape[0]):
        s = 0.0
        for j in range(x.size):
            s += m[i, j] * x[j]
        out[i] = s
    return out


@njit(cache=True)
def _steady(gm, base, mats, vecs, gamma_source):
    """Solve (base + sum_g gm_g mats_g) x = vecs^T gamma_source (SPD) by Cholesky."""
    r = base.shape[0]
    a = np.empty((r, r))
    for i in range(r):
        for j in range(i + 1):
            s = 0.5 * (base[i, j] + base[j, i])
            for g in range(gm.size):
                s += gm[g] * 0.5 * (mats[g, i, j] + mats[g, j, i])
            a[i, j] = s
    x = np.zeros(r)
    for g in range(vecs.shape[0]):
        for i in range(r):
            x[i] += vecs[g, i] * gamma_source[g]
    return _cholesky_solve(a, x)


class ReducedModel:
    """Steps of the projected system; its state is the r reduced coordinates."""

    def __init__(self, basis, conduction_r, mats, matrix_group, vecs, positions_r, energy_r):
        self.basis = basis  # (cells x r), C-orthonormal columns
        self._base = conduction_r  # Phi^T K Phi
        self._mats = mats  # (matrix groups x r x r)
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

    def solve(self, state, gamma, source_k, dt_s):
        """One Crank-Nicolson step in reduced coordinates."""
        gm = np.empty(self._mats.shape[0])
        gm[self._matrix_group] = gamma  # every face group of a matrix group has the same gamma
        return _reduced_step(
            state, gm, gamma * source_k, self._base, self._mats, self._vecs, 1.0 / dt_s
        )

    def steady(self, gamma, gamma_source):
        """Reduced steady state for (lap-mean) gamma and gamma x source per face group."""
        gm = np.empty(self._mats.shape[0])
        gm[self._matrix_group] = gamma
        return _steady(gm, self._base, self._mats, self._vecs,
                       np.ascontiguousarray(gamma_source, dtype=float))

    def outputs(self, state):
        """(position temperatures, a_g . T per face group)."""
        return _matvec(self._positions, state), _matvec(self._vecs, state)

    def stored_j(self, state):
        """Sum C_i T_i (J)."""
        return float(_matvec(self._energy[None, :], state)[0])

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


def _snapshots(system, boundary):
    """Rational-Krylov responses over flows, operating points and shifts.

    Two kinds of right-hand side per flow: every source pattern, and C x the steady fields of the
    other sampled flows at the same operating point. The second are the Laplace transforms of a
    field left by one flow relaxing under another: without them a flow jump between the pump's
    limits (the PID) is not in the span.
    """
    k = system.conduction.tocsc()
    cap = sparse.diags(system.capacity_j_k)
    area_t = system.group_area.T.tocsr()
    sources = [np.flatnonzero(boundary.source_ids == s) for s in np.unique(boundary.source_ids)]
    zero = np.zeros(boundary.n_segments)
    cases = {}
    for flow in BASIS_FLOWS_KG_S:
        for point in BASIS_POINTS:
            gamma, _ = boundary.conditions(flow, point[0], point[1], zero)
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
    # Matrix groups: faces with the same h-scale and resistance share gamma at every step.
    keys = np.stack([system.group_kind, system.group_scale, system.group_resistance]).T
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


def _system_digest(system):
    """A hash of the assembled system's arrays.

    The cache then follows the geometry and assembly code, not only the parameters: with
    CACHE_VERSION alone, two code versions could share a key.
    """
    digest = hashlib.sha256()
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
            CACHE_VERSION,
            _system_digest(system),
            params.geometry,
            params.mesh,
            params.materials,
            params.gas,
            params.water,
            params.solver['rom_tolerance'],
            config.engine,
            config.combustion,
            BASIS_FLOWS_KG_S,
            BASIS_POINTS,
            BASIS_SHIFTS_1_S,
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
