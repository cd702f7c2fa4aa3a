"""Space-filling samples of the unit cube, equal to scipy.stats.qmc's for the same seed.

`sobol` and `latin_hypercube` give, bit for bit, what `qmc.Sobol(d, scramble=True, rng=seed)
.random(n)` and `qmc.LatinHypercube(d, rng=seed).random(n)` give (scipy 1.17; test_studies.py
compares them): the Monte Carlo's samples.csv did not change when this replaced scipy.stats,
whose import took longer than the sampling. Only numpy is used: the same draws, in the same
order, from the generator scipy makes of an integer seed (`_generator`).

Sobol: Joe and Kuo's direction numbers (new-joe-kuo-6.21201, first three dimensions), 30 bits,
scrambled by a random lower-triangular matrix per dimension (linear matrix scrambling) and a
random digital shift, points in Gray-code order starting with the shifted origin.
"""
import numpy as np

BITS = 30
# Primitive polynomial (degree s, coefficient bits a_1..a_{s-1}) and initial m_1..m_s per
# dimension; dimension 1 is the van der Corput sequence (all m_j = 1).
_DIRECTIONS = ((0, 0, ()), (1, 0, (1,)), (2, 1, (1, 3)))
MAX_DIM = len(_DIRECTIONS)


def _direction_numbers(d):
    """(d, BITS) uint64: v_j = m_j 2^(BITS - j), m_j by the Sobol recurrence."""
    v = np.zeros((d, BITS), dtype=np.uint64)
    for dim, (degree, coefficients, initial) in enumerate(_DIRECTIONS[:d]):
        m = [1] * BITS if degree == 0 else list(initial)
        while len(m) < BITS:
            j = len(m)
            value = m[j - degree] ^ (m[j - degree] << degree)
            for k in range(1, degree):
                if (coefficients >> (degree - 1 - k)) & 1:
                    value ^= m[j - k] << k
            m.append(value)
        v[dim] = [mj << (BITS - 1 - j) for j, mj in enumerate(m)]
    return v


def _generator(seed):
    """The generator scipy's engines make of an integer seed: default_rng(seed)'s first child."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(0,))))


def _parity(x):
    """Parity of each uint64 (bit count mod 2)."""
    for shift in (32, 16, 8, 4, 2, 1):
        x = x ^ (x >> np.uint64(shift))
    return x & np.uint64(1)


def sobol(n, d, seed):
    """The first n points of the scrambled Sobol sequence in [0, 1)^d (d <= MAX_DIM), seeded."""
    if not 1 <= d <= MAX_DIM:
        raise ValueError(f'd = {d}: 1..{MAX_DIM} dimensions')
    rng = _generator(seed)
    weights = 2 ** np.arange(BITS, dtype=np.uint64)
    shift = (rng.integers(2, size=(d, BITS), dtype=np.uint32).astype(np.uint64)
             * weights).sum(axis=1)
    lower = np.tril(rng.integers(2, size=(d, BITS, BITS), dtype=np.uint32)).astype(np.uint64)
    lower[:, np.arange(BITS), np.arange(BITS)] = 1
    # row p of the matrix as an integer, column k weighted 2^(BITS-1-k): bit BITS-1-k
    rows = (lower * weights[::-1]).sum(axis=2)
    v = _direction_numbers(d)
    # scrambled v[j]: bit i is the parity of (row BITS-1-i) AND v[j]
    scrambled = np.zeros_like(v)
    for i in range(BITS):
        scrambled |= _parity(rows[:, BITS - 1 - i, None] & v) << np.uint64(i)
    # Gray-code order: point k+1 = point k XOR v[lowest zero bit of k]
    k = np.arange(max(n - 1, 0), dtype=np.uint64)
    lowest_zero = np.log2((~k & (k + np.uint64(1))).astype(float)).astype(np.int64)
    steps = scrambled.T[lowest_zero]                              # (n - 1, d)
    points = np.bitwise_xor.accumulate(np.vstack([shift[None, :], steps]), axis=0)
    return points[:n] * (1.0 / 2 ** BITS)


def latin_hypercube(n, d, seed):
    """A randomised Latin hypercube of n points in [0, 1)^d, seeded."""
    rng = _generator(seed)
    offsets = rng.uniform(size=(n, d))
    perms = np.tile(np.arange(1, n + 1), (d, 1))
    for i in range(d):
        rng.shuffle(perms[i, :])
    return (perms.T - offsets) / n


def scale(unit, low, high):
    """Unit-cube points to the box [low, high] per column."""
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    return unit * (high - low) + low
