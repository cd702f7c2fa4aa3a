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

This module is the model at run time (`ReducedModel`); the basis is built in rom_basis.py, the
compiled linear algebra of its step is rom_kernels.py, the on-disk cache keyed by content
rom_cache.py (`reduced_model`: what the plant calls).
"""

import numpy as np

from thermal_mgmt.model.detailed.rom_kernels import (
    _apply,
    _assemble_half,
    _reduced_step,
    _spd_solve,
)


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
