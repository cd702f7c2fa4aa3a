"""The full model's step: Crank-Nicolson, solved by Jacobi-preconditioned CG in compiled code.

(C/dt + A/2) T_{k+1} = (C/dt - A/2) T_k + sum_g gamma_g T_g a_g, A = K + sum_g gamma_g D_g, the
inputs held over the step (backward Euler's first-order error moved lap means by 0.18 K between
dt 10 and 5 ms; the trapezoidal rule is second order). D_g = diag(a_g) holds group g's face areas
per cell, gamma_g its conductance per area this step and T_g its gas or water temperature. Only
the diagonal changes from step to step, so the system is symmetric positive definite with a
fixed pattern: CG from the quadratic extrapolation of the last three steps converges in a few
iterations (at 1e-6 K, 4.5 a step on the default lap against 5.6 from the linear one).
"""

import numpy as np
from numba import njit


@njit(cache=True, fastmath=True)
def _cg(indptr, indices, offdiag, diag, r, x, tolerance, max_iterations):
    """Solve in place from x and its residual r (overwritten); returns the iterations.

    Stops when max |r_i / A_ii| < tolerance (K).
    """
    n = r.size
    z = np.empty(n)
    d = np.empty(n)
    q = np.empty(n)
    rz = 0.0
    worst = 0.0
    for i in range(n):
        z[i] = r[i] / diag[i]
        d[i] = z[i]
        rz += r[i] * z[i]
        worst = max(worst, abs(z[i]))
    for iteration in range(max_iterations):
        if worst < tolerance:
            return iteration
        dq = 0.0
        for i in range(n):
            s = diag[i] * d[i]
            for p in range(indptr[i], indptr[i + 1]):
                s += offdiag[p] * d[indices[p]]
            q[i] = s
            dq += d[i] * s
        alpha = rz / dq
        rz_new = 0.0
        worst = 0.0
        for i in range(n):
            x[i] += alpha * d[i]
            r[i] -= alpha * q[i]
            z[i] = r[i] / diag[i]
            rz_new += r[i] * z[i]
            worst = max(worst, abs(z[i]))
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            d[i] = z[i] + beta * d[i]
    return max_iterations


@njit(cache=True, fastmath=True)
def _matvec(indptr, indices, offdiag, diag, x):
    out = np.empty(x.size)
    for i in range(x.size):
        s = diag[i] * x[i]
        for p in range(indptr[i], indptr[i + 1]):
            s += offdiag[p] * x[indices[p]]
        out[i] = s
    return out


@njit(cache=True)
def _boundary(face_cell, face_group, face_area, gamma, source_k, n):
    diag = np.zeros(n)
    rhs = np.zeros(n)
    for f in range(face_cell.size):
        g = face_area[f] * gamma[face_group[f]]
        diag[face_cell[f]] += g
        rhs[face_cell[f]] += g * source_k[face_group[f]]
    return diag, rhs


def _extrapolate(history, state):
    """CG's first guess of T_{k+1}: the polynomial through the last states (quadratic on)."""
    if len(history) == 2:
        return 3.0 * (state - history[1]) + history[0]
    if len(history) == 1:
        return 2.0 * state - history[0]
    return state.copy()


class FullModel:
    """Crank-Nicolson steps of the assembled System (state: the cell temperatures)."""

    def __init__(self, system, tolerance_k, max_iterations=500):
        self.system = system
        k = system.conduction.tocsr()
        self._kdiag = k.diagonal().copy()
        off = k - _diag(self._kdiag)
        off.eliminate_zeros()
        off.sort_indices()
        self._indptr, self._indices = off.indptr, off.indices
        self._half_off = 0.5 * off.data          # Crank-Nicolson: A/2 on both sides
        faces = system.group_area.tocoo()
        self._face_group, self._face_cell, self._face_area = faces.row, faces.col, faces.data
        self.tolerance_k = tolerance_k
        self.max_iterations = max_iterations
        self.iterations = 0
        self._history = ()   # the last states solved from, oldest first (at most two)

    def reset(self, temperature_k):
        """Forget the extrapolation history (a new start)."""
        self._history = ()
        return np.full(self.system.cells, float(temperature_k))

    def solve(self, state, gamma, source_k, dt_s):
        """T_{k+1} from T_k = state for this step's group conductances and temperatures."""
        cap = self.system.capacity_j_k / dt_s
        diag_b, rhs_b = _boundary(
            self._face_cell, self._face_group, self._face_area, gamma, source_k, state.size
        )
        half = 0.5 * (self._kdiag + diag_b)
        x = _extrapolate(self._history, state)
        # The residual of x, (C/dt - A/2) T_k + b - (C/dt + A/2) x, with one product with A/2.
        r = cap * (state - x) + rhs_b - _matvec(
            self._indptr, self._indices, self._half_off, half, state + x
        )
        self.iterations = _cg(self._indptr, self._indices, self._half_off, cap + half, r, x,
                              self.tolerance_k, self.max_iterations)
        if self.iterations >= self.max_iterations:
            raise RuntimeError(f'CG did not converge in {self.max_iterations} iterations')
        self._history = (self._history + (state,))[-2:]
        return x

    def advance(self, state, gamma, source_k, dt_s):
        """One step (`solve`) with its outputs.

        Returns (new state, its position temperatures, a_g . T per group at the step's
        mid-state (T_k + T_{k+1}) / 2).
        """
        x = self.solve(state, gamma, source_k, dt_s)
        positions, a_dot_new = self.outputs(x)
        return x, positions, 0.5 * (self.system.group_area @ state + a_dot_new)

    def steady(self, gamma, gamma_source):
        """Steady state for (lap-mean) gamma and gamma x source per face group (direct solve).

        A sparse LU with a symmetric ordering and diagonal pivots (the matrix is SPD): several
        times faster than the default column ordering.
        """
        from scipy import sparse
        from scipy.sparse.linalg import splu

        area_t = self.system.group_area.T.tocsr()
        a = (self.system.conduction + sparse.diags(area_t @ gamma)).tocsc()
        self._history = ()
        lu = splu(a, permc_spec='MMD_AT_PLUS_A', diag_pivot_thresh=0.0,
                  options={'SymmetricMode': True})
        return lu.solve(area_t @ gamma_source)

    def outputs(self, state):
        """(position temperatures, a_g . T per group) of a state."""
        return self.system.positions @ state, self.system.group_area @ state

    def stored_j(self, state):
        """Sum of C_i T_i (J, relative to 0 K)."""
        return float(self.system.capacity_j_k @ state)

    def field(self, state):
        """The cell temperature field of a state (a copy: the state is the field)."""
        return state.copy()


def _diag(values):
    from scipy import sparse

    return sparse.diags(values).tocsr()
