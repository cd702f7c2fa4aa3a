"""JUnit XML of scenario results: one test suite per scenario, one test case per expectation.

The layout CI systems read (Jenkins, GitLab, GitHub actions' reporters; the JUnit 10 schema of
Jenkins' xunit plugin): `testsuites` > `testsuite` (tests, failures, errors, skipped, time) >
`testcase` (classname, name, time) with a `failure` (message: measured, limit, unit) when the
expectation fails; the measured value of a passing one is in its `system-out`. The graph run of
each scenario is a test case too (`graph run`): a killed, hung or stalled run fails it.
"""
import socket
import time
import xml.etree.ElementTree as ET

CLASS_PREFIX = 'thermal_mgmt.hil'
RUN_CASE = 'graph run'


def _case(suite, scenario, name, seconds, failure=None, kind='', output=''):
    case = ET.SubElement(suite, 'testcase', classname=f'{CLASS_PREFIX}.{scenario}', name=name,
                         time=f'{seconds:.3f}')
    if failure is not None:
        ET.SubElement(case, 'failure', message=failure, type=kind).text = failure
    if output:
        ET.SubElement(case, 'system-out').text = output
    return case


def junit_xml(results):
    """The XML document (str) of a list of `verdicts.ScenarioResult`."""
    root = ET.Element('testsuites', name='thermal-mgmt test')
    total = failures = 0
    stamp = time.strftime('%Y-%m-%dT%H:%M:%S')
    for r in results:
        cases = 1 + len(r.verdicts)
        failed = (not r.run_ok) + sum(not v.passed for v in r.verdicts)
        total, failures = total + cases, failures + failed
        suite = ET.SubElement(root, 'testsuite', name=r.name, tests=str(cases),
                              failures=str(failed), errors='0', skipped='0',
                              time=f'{r.wall_s:.3f}', timestamp=stamp,
                              hostname=socket.gethostname())
        props = ET.SubElement(suite, 'properties')
        for key, value in (('scenario', r.path), ('bag', r.bag),
                           ('expected_verdict', r.expected_verdict), ('reason', r.reason)):
            ET.SubElement(props, 'property', name=key, value=value or '')
        _case(suite, r.name, RUN_CASE, r.wall_s, r.run_problem or None, 'run',
              f'bag: {r.bag}')
        for v in r.verdicts:
            _case(suite, r.name, v.name, 0.0, None if v.passed else v.message(), v.kind,
                  v.message() if v.passed else '')
        if r.expected_verdict != 'PASS':
            ET.SubElement(suite, 'system-out').text = (
                f'expected verdict {r.expected_verdict}: {r.reason}')
    root.set('tests', str(total))
    root.set('failures', str(failures))
    root.set('errors', '0')
    root.set('time', f'{sum(r.wall_s for r in results):.3f}')
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding='unicode') \
        + '\n'
