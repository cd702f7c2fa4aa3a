"""The compiled linear algebra of the reduced model's step (rom.py).

Packed lower triangles, a register-blocked Cholesky, the step fused with its outputs.

Every sum runs in a loop of its own that stores nothing: LLVM then cannot vectorise it behind a
run-time overlap check whose fallback adds in another order, so a step's last bits do not
depend on where its arrays lie (test/test_detailed_numerics.py).
"""
import numpy as np
from numba import njit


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
