"""JitterHistogram: p50/p99/max of period deviations in constant memory, against numpy."""
import numpy as np
import pytest

from thermal_mgmt.periods import JitterHistogram

PERIOD_NS = 10_000_000   # 100 Hz


def _ticks(deviations_ns, rng):
    """Tick times whose intervals deviate from the period by `deviations_ns` (random sign)."""
    signs = rng.choice([-1, 1], size=deviations_ns.size)
    intervals = PERIOD_NS + signs * deviations_ns
    return np.concatenate([[0], np.cumsum(intervals)]).astype(np.int64)


@pytest.mark.parametrize('name, make', [
    # a real-time ring: tens of us typical, a heavy tail of late ticks up to tens of ms
    ('lognormal', lambda rng, n: rng.lognormal(np.log(20_000), 1.2, n)),
    ('uniform', lambda rng, n: rng.uniform(0, 5_000_000, n)),
    ('sub-floor', lambda rng, n: rng.uniform(0, 900, n)),
])
def test_percentiles_match_numpy_on_the_full_list(name, make):
    rng = np.random.default_rng(7)
    ticks = _ticks(np.round(make(rng, 200_000)).astype(np.int64), rng)
    histogram = JitterHistogram(PERIOD_NS)
    for now in ticks.tolist():
        histogram.tick(now)
    dev_ms = np.abs(np.diff(ticks) - PERIOD_NS) / 1e6
    values = histogram.values()
    assert values['periods'] == dev_ms.size
    assert values['jitter_max_ms'] == dev_ms.max()
    for q in (50, 99):
        # 1 % bins; deviations under the 1 us floor are reported as at most 1 us
        assert values[f'jitter_p{q}_ms'] == pytest.approx(np.percentile(dev_ms, q),
                                                          rel=0.01, abs=1e-3)


def test_memory_does_not_grow_with_the_run():
    histogram = JitterHistogram(PERIOD_NS)
    bins = len(histogram.counts)
    for k in range(100_000):
        histogram.tick(k * PERIOD_NS + (k % 7) * 50_000)
    histogram.add(10 ** 15)       # far past the last bin edge: counted there, max exact
    assert len(histogram.counts) == bins
    assert histogram.values()['jitter_max_ms'] == 1e9


def test_too_few_ticks_and_bad_period():
    histogram = JitterHistogram(PERIOD_NS)
    histogram.tick(0)
    histogram.tick(PERIOD_NS)
    assert histogram.values() == {}
    with pytest.raises(ValueError):
        JitterHistogram(0)
