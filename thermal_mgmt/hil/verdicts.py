"""Verdicts: one per expectation, one per scenario (its run and its expectations), the summary."""
import math
from dataclasses import dataclass, field

PASS, FAIL = 'PASS', 'FAIL'
SYMBOL = {'max': '<=', 'min': '>='}


@dataclass
class Verdict:
    """One expectation's result: measured against the limit (None: could not be measured)."""

    name: str
    kind: str
    measured: float
    limit: float
    unit: str
    sense: str
    passed: bool
    detail: str = ''

    @classmethod
    def compare(cls, name, kind, measured, limit, unit, sense):
        """PASS if measured <= limit ('max') or >= limit ('min'); NaN never passes."""
        ok = (measured <= limit) if sense == 'max' else (measured >= limit)
        return cls(name, kind, measured, limit, unit, sense, bool(ok and not math.isnan(measured)))

    @property
    def verdict(self):
        """PASS or FAIL."""
        return PASS if self.passed else FAIL

    def measured_text(self):
        """The measured value for people (6 significant digits)."""
        return '-' if self.measured is None else f'{self.measured:.6g}'

    def message(self):
        """One line: measured, limit and unit (the JUnit message)."""
        if self.measured is None:
            return f'not measured: {self.detail}'
        return (f'measured {self.measured_text()} {self.unit}, limit {SYMBOL[self.sense]} '
                f'{self.limit:g} {self.unit}' + (f' ({self.detail})' if self.detail else ''))

    def to_dict(self):
        """JSON-ready (inf and NaN as strings)."""
        m = self.measured
        return {'name': self.name, 'kind': self.kind, 'verdict': self.verdict,
                'measured': m if m is None or math.isfinite(m) else str(m),
                'limit': self.limit, 'unit': self.unit, 'sense': self.sense,
                'detail': self.detail}


@dataclass
class ScenarioResult:
    """A scenario's run (ok, or what went wrong) and its expectations' verdicts."""

    name: str
    path: str
    description: str
    expected_verdict: str
    reason: str
    bag: str
    run_ok: bool
    run_problem: str = ''
    wall_s: float = 0.0
    verdicts: list = field(default_factory=list)
    plot: dict = field(default_factory=dict)     # time series and fault windows for the report

    @property
    def passed(self):
        """The run completed and every expectation passed."""
        return self.run_ok and all(v.passed for v in self.verdicts)

    @property
    def verdict(self):
        """PASS or FAIL."""
        return PASS if self.passed else FAIL

    @property
    def as_expected(self):
        """The verdict is the one the scenario file expects."""
        return self.verdict == self.expected_verdict

    def to_dict(self):
        """JSON-ready."""
        return {'name': self.name, 'path': self.path, 'verdict': self.verdict,
                'expected_verdict': self.expected_verdict, 'reason': self.reason,
                'bag': self.bag, 'run_ok': self.run_ok, 'run_problem': self.run_problem,
                'wall_s': self.wall_s, 'expectations': [v.to_dict() for v in self.verdicts]}


def summary(results):
    """One line: scenarios and expectations passed, failures the files expect."""
    n_exp = sum(len(r.verdicts) for r in results)
    ok_exp = sum(v.passed for r in results for v in r.verdicts)
    failed = [r for r in results if not r.passed]
    expected = [r for r in failed if r.expected_verdict == FAIL]
    text = (f'{len(results) - len(failed)} of {len(results)} scenario(s) passed, {ok_exp} of '
            f'{n_exp} expectation(s)')
    if expected:
        text += (f'; {len(expected)} failure(s) expected by the scenario file '
                 f'({", ".join(r.name for r in expected)})')
    surprises = [r for r in results if not r.as_expected and r.passed]
    if surprises:
        text += f'; expected to fail but passed: {", ".join(r.name for r in surprises)}'
    return text
