"""`thermal-mgmt test SCENARIO...`: HIL test sequences with faults, verdicts, JUnit and a report.

Every scenario file is validated before anything runs (bad input: one line, exit 2). Each then
runs as a graph run in a worker process of its own (`graph.scenario`), on its own ROS domain
(job slot i of --jobs uses domain BASE + i, so parallel runs never share one) and recorded to its
own bag under --out; its expectations are evaluated from that bag. A run that outlives its
timeout is stopped (SIGTERM, then SIGKILL of its processes) and its verdict is FAIL; so is a run
whose worker dies.
"""
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from thermal_mgmt import topics
from thermal_mgmt.errors import UserError

# after SIGTERM of a hung run: the launcher's clean stop (bag closed) gets this long, then SIGKILL
STOP_GRACE_S = 15.0
# a run's default wall limit: start-up plus this many wall s per simulated s
TIMEOUT_BASE_S, TIMEOUT_PER_SIM_S = 60.0, 3.0
MAX_DOMAIN_ID = 232
# Linux: domains above 101 put DDS ports into the ephemeral range
LINUX_DOMAIN_IDS = 101


def register(sub):
    """Add `test`."""
    p = sub.add_parser('test', help='run HIL scenarios (faults, expectations): verdicts, JUnit '
                                    'XML, HTML report')
    p.add_argument('scenarios', nargs='+', metavar='SCENARIO',
                   help='scenario files (YAML, docs/hil.md), e.g. config/scenarios/*.yaml')
    p.add_argument('--junit', metavar='FILE', help='write JUnit XML (one test case per '
                                                   'expectation) to FILE')
    p.add_argument('--report', metavar='FILE', help='write a self-contained HTML report')
    p.add_argument('--jobs', type=int, default=1, metavar='N',
                   help='scenarios run in parallel (default 1), each on its own domain')
    p.add_argument('--out', metavar='DIR',
                   help='directory of the bags, one per scenario (default bags/test_<time>)')
    p.add_argument('--domain-id', type=int, metavar='BASE',
                   help='ROS_DOMAIN_ID of job slot 0; slot i uses BASE + i (default: '
                        'ROS_DOMAIN_ID, else one in 1..101 from the process id)')
    p.add_argument('--json', action='store_true', help='print the results as JSON')
    p.set_defaults(func=cmd_test)


def _say(text):
    print(f'thermal-mgmt test: {text}', file=sys.stderr, flush=True)


def _default_domain(jobs):
    """ROS_DOMAIN_ID if set, else one from this process's id in 1..101 (not the common 0)."""
    if os.environ.get('ROS_DOMAIN_ID', '').isdigit():
        return int(os.environ['ROS_DOMAIN_ID'])
    return 1 + os.getpid() % (LINUX_DOMAIN_IDS - jobs)


def _check_output(path, option):
    """An output file must be writable where it goes (checked before anything runs)."""
    if path is None:
        return
    directory = Path(path).resolve().parent
    if not directory.is_dir():
        raise UserError(f'{option} {path}: directory {directory} does not exist')
    try:    # a file created beside it says more than access() (read-only mounts, /proc, root)
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as exc:
        raise UserError(f'{option} {path}: not writable ({exc.strerror})') from None


class _Job:
    """One scenario's worker process."""

    def __init__(self, scenario, bag, domain_id, timeout_s):
        self.scenario, self.bag, self.domain_id = scenario, bag, domain_id
        self.timeout_s = timeout_s
        self.workdir = tempfile.mkdtemp(prefix='thermal_mgmt_test_')
        self.result_path = Path(self.workdir) / 'result.json'
        spec = Path(self.workdir) / 'spec.json'
        spec.write_text(json.dumps({'scenario': scenario.path, 'bag': str(bag),
                                    'domain_id': domain_id, 'workdir': self.workdir,
                                    'result': str(self.result_path)}))
        self.log_path = Path(self.workdir) / 'worker.log'
        self.log = open(self.log_path, 'wb')
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'thermal_mgmt.graph.scenario', str(spec)],
            stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        self.stopped = None     # why the command stopped it
        self.term_at = None

    def poll(self):
        """True once the worker has ended (stops it when it outlives its timeout)."""
        if self.proc.poll() is not None:
            return True
        now = time.monotonic()
        if self.term_at is None and now - self.t0 > self.timeout_s:
            self.stopped = f'no result within its timeout of {self.timeout_s:g} s: stopped (hung?)'
            self.term_at = now
            self._signal(signal.SIGTERM)
        elif self.term_at is not None and now - self.term_at > STOP_GRACE_S:
            self._signal(signal.SIGKILL)
        return False

    def _signal(self, sig):
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass

    def kill(self):
        """End the worker and its processes now (the command itself is interrupted)."""
        self._signal(signal.SIGTERM)
        try:
            self.proc.wait(STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            self._signal(signal.SIGKILL)
            self.proc.wait()

    def result(self):
        """The worker's result dict (None if it wrote none)."""
        self.log.close()
        try:
            return json.loads(self.result_path.read_text())
        except (OSError, ValueError):
            return None

    def log_tail(self, lines=3):
        """The last lines of the worker's log (why it failed)."""
        try:
            text = self.log_path.read_text(errors='replace').strip().splitlines()
        except OSError:
            return ''
        return ' | '.join(text[-lines:])


def _finish(job):
    """The ScenarioResult of a finished job: run problem, expectations from its bag."""
    import shutil

    from thermal_mgmt.graph.scenario import run_problem, run_record
    from thermal_mgmt.hil.expectations import evaluate
    from thermal_mgmt.hil.verdicts import ScenarioResult, Verdict
    s = job.scenario
    result = job.result()
    problem = job.stopped or run_problem(s, result)
    if problem and result is None and not job.stopped:
        problem += f' (exit code {job.proc.returncode}; {job.log_tail()})'
    out = ScenarioResult(s.name, s.path, s.description, s.expected_verdict, s.reason,
                         str(job.bag), run_ok=not problem, run_problem=problem,
                         wall_s=time.monotonic() - job.t0)
    record = None
    if (Path(job.bag) / 'metadata.yaml').exists():
        try:
            record, out.plot = run_record(job.bag, s)
        except UserError as exc:
            out.run_ok, out.run_problem = False, problem or f'bag: {exc}'
    for e in s.expectations:
        if record is None:
            out.verdicts.append(Verdict(e.name, e.kind, None, e.limit, e.unit, e.sense, False,
                                        'no complete bag of the run'))
            continue
        reference = None
        ref = e.params.get('reference_bag')
        if ref:
            path = ref if Path(ref).exists() else str(Path(s.path).parent / ref)
            try:
                reference, _ = run_record(path)
            except UserError as exc:
                out.verdicts.append(Verdict(e.name, e.kind, None, e.limit, e.unit, e.sense,
                                            False, f'reference bag: {exc}'))
                continue
        out.verdicts.append(evaluate(e, record, reference))
    if out.run_ok:
        shutil.rmtree(job.workdir, ignore_errors=True)
    else:
        for v in out.verdicts:   # what a partial bag shows is reported, but not judged a pass
            if v.passed:
                v.passed, v.detail = False, 'the run did not complete'
        out.run_problem += f' (worker log: {job.log_path})'
    return out


def _run_all(scenarios, durations, out_dir, jobs, base_domain):
    pending = list(scenarios)
    running, results, free = [], {}, list(range(jobs))
    try:
        while pending or running:
            while pending and free:
                s = pending.pop(0)
                slot = free.pop(0)
                timeout = s.timeout_s or TIMEOUT_BASE_S + TIMEOUT_PER_SIM_S * durations[s.name]
                job = _Job(s, out_dir / s.name, base_domain + slot, timeout)
                job.slot = slot
                running.append(job)
                _say(f'{s.name}: running (domain {job.domain_id}, bag {job.bag})' + (
                    f'; waiting for the external controller {s.external} on '
                    f'{topics.candidate_command_topic(s.external)}' if s.external else ''))
            for job in [j for j in running if j.poll()]:
                running.remove(job)
                free.append(job.slot)
                results[job.scenario.name] = r = _finish(job)
                _say(f'{r.name}: {r.verdict} in {r.wall_s:.1f} s'
                     + (f' ({r.run_problem})' if r.run_problem else ''))
            time.sleep(0.05)
    except KeyboardInterrupt:
        for job in running:
            job.kill()
        raise
    return [results[s.name] for s in scenarios]


def _print(results):
    for r in results:
        expect = f' (expected {r.expected_verdict}: {r.reason})' \
            if r.expected_verdict != 'PASS' else ''
        print(f'{r.name}: {r.verdict}{expect}')
        if r.run_problem:
            print(f'  FAIL  graph run: {r.run_problem}')
        for v in r.verdicts:
            print(f'  {v.verdict}  {v.name}: {v.message()}')
        print(f'  bag: {r.bag}')


def _write(path, option, text, out_dir):
    from thermal_mgmt.atomic import atomic_write_text
    try:
        atomic_write_text(path, text)
    except OSError as exc:
        raise UserError(f'{option} {path}: cannot write ({exc.strerror}); the bags in '
                        f'{out_dir} are complete') from None


def cmd_test(args):
    """`thermal-mgmt test`."""
    from thermal_mgmt.graph.scenario import check_run
    from thermal_mgmt.hil.schema import load_scenario
    from thermal_mgmt.hil.verdicts import summary
    if args.jobs < 1:
        raise UserError(f'--jobs {args.jobs}: at least 1')
    scenarios = [load_scenario(p) for p in args.scenarios]
    seen = {}
    for s in scenarios:
        if s.name in seen:
            raise UserError(f'{s.path}: name "{s.name}" is also the name of {seen[s.name]} '
                            '(each scenario records to a bag of its name)')
        seen[s.name] = s.path
    durations = {s.name: check_run(s) for s in scenarios}
    _check_output(args.junit, '--junit')
    _check_output(args.report, '--report')
    jobs = min(args.jobs, len(scenarios))
    base = args.domain_id if args.domain_id is not None else _default_domain(jobs)
    if not 0 <= base <= MAX_DOMAIN_ID - jobs + 1:
        raise UserError(f'--domain-id {base}: with {jobs} job(s) must be in '
                        f'0..{MAX_DOMAIN_ID - jobs + 1}')
    out_dir = Path(args.out or Path('bags') / time.strftime('test_%Y-%m-%d_%H-%M-%S'))
    for s in scenarios:
        bag = out_dir / s.name
        if bag.exists() and any(bag.iterdir()):
            raise UserError(f'--out {out_dir}: {bag} exists and is not empty; choose a new '
                            'directory')
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f'--out {out_dir}: cannot create ({exc.strerror})') from None
    results = _run_all(scenarios, durations, out_dir, jobs, base)
    if args.json:
        print(json.dumps({'scenarios': [r.to_dict() for r in results],
                          'summary': summary(results)}, indent=2))
    else:
        _print(results)
        print(summary(results))
    if args.junit:
        from thermal_mgmt.hil.junit import junit_xml
        _write(args.junit, '--junit', junit_xml(results), out_dir)
    if args.report:
        from thermal_mgmt.hil.report import html_report
        _write(args.report, '--report', html_report(results), out_dir)
    return 0 if all(r.passed for r in results) else 1
