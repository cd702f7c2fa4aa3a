"""The self-contained HTML report of scenario results: one section per scenario.

Each section has the verdict table (expectation, measured, limit, verdict), the temperature and
flow plot of the run with the fault windows shaded and the controller switches marked, and the
bag's path. The plots are PNG inside the page (data: URIs): the file needs nothing else.
"""
import base64
import html
import io

from thermal_mgmt.hil.verdicts import summary

STYLE = """
body { font-family: sans-serif; margin: 2em; color: #222; max-width: 1100px; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.5em 0; }
td, th { border: 1px solid #ccc; padding: 0.3em 0.7em; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.PASS { background: #1a7f37; color: white; font-weight: bold; }
.FAIL { background: #cf222e; color: white; font-weight: bold; }
.expected { background: #fff8c5; padding: 0.4em; border-left: 4px solid #d4a72c; }
code { background: #f3f3f3; padding: 0 0.2em; }
img { max-width: 100%; border: 1px solid #ddd; }
"""
FAULT_COLOUR = '#ff9f1c'


def plot_png(plot, title):
    """PNG bytes of a run's temperature (solid and reading) and flow, faults shaded."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure
    fig = Figure(figsize=(10, 5.2), dpi=90)
    ax_t, ax_m = fig.subplots(2, 1, sharex=True, gridspec_kw={'height_ratios': [3, 2]})
    t = plot['time_s']
    ax_t.plot(t, plot['temperature_k'], color='#c0392b', lw=1.0, label='head (solid)')
    if plot.get('sensor_k') is not None:
        ax_t.plot(t, plot['sensor_k'], color='#2c3e50', lw=0.7, alpha=0.8,
                  label='sensor reading (what the controller saw)')
    if plot.get('target_k'):
        ax_t.axhline(plot['target_k'], color='grey', ls=':', lw=1, label='target')
    ax_m.plot(t, plot['flow_kg_s'], color='#2471a3', lw=1.0, label='pump flow')
    for ax in (ax_t, ax_m):
        for start, end, name in plot['faults']:
            ax.axvspan(start, end, color=FAULT_COLOUR, alpha=0.25, lw=0)
        for at, active, reason in plot['switches']:
            ax.axvline(at, color='#6c3483', lw=0.8, ls='--')
        ax.grid(alpha=0.3)
    for start, end, name in plot['faults']:
        ax_t.text(start, 1.0, f' {name}', transform=ax_t.get_xaxis_transform(), va='top',
                  fontsize=8, color='#a04000')
    for at, active, reason in plot['switches']:
        ax_m.text(at, 1.0, f' -> {active}', transform=ax_m.get_xaxis_transform(), va='top',
                  fontsize=8, color='#6c3483')
    ax_t.set_ylabel('temperature, K')
    ax_m.set_ylabel('flow, kg/s')
    ax_m.set_xlabel('time, s')
    ax_t.legend(loc='lower right', fontsize=8)
    ax_t.set_title(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format='png')
    return buf.getvalue()


def _section(r):
    e = html.escape
    rows = []
    if not r.run_ok:
        rows.append(f'<tr><td>graph run</td><td colspan="2">{e(r.run_problem)}</td>'
                    '<td class="FAIL">FAIL</td></tr>')
    for v in r.verdicts:
        measured = e(v.measured_text() + (f' {v.unit}' if v.measured is not None else '')
                     + (f' ({v.detail})' if v.detail else ''))
        limit = e(f'{"<=" if v.sense == "max" else ">="} {v.limit:g} {v.unit}')
        rows.append(f'<tr><td>{e(v.name)}</td><td class="num">{measured}</td>'
                    f'<td class="num">{limit}</td><td class="{v.verdict}">{v.verdict}</td></tr>')
    parts = [f'<section id="{e(r.name)}"><h2>{e(r.name)}: '
             f'<span class="{r.verdict}">&nbsp;{r.verdict}&nbsp;</span></h2>']
    if r.description:
        parts.append(f'<p>{e(r.description)}</p>')
    if r.expected_verdict != 'PASS':
        parts.append(f'<p class="expected">This scenario is expected to '
                     f'{"fail" if r.expected_verdict == "FAIL" else r.expected_verdict}: '
                     f'{e(r.reason)}</p>')
    parts.append('<table><tr><th>expectation</th><th>measured</th><th>limit</th>'
                 '<th>verdict</th></tr>' + ''.join(rows) + '</table>')
    if r.plot:
        png = base64.b64encode(plot_png(r.plot, r.name)).decode('ascii')
        parts.append(f'<img alt="temperature and flow of {e(r.name)}, fault windows shaded" '
                     f'src="data:image/png;base64,{png}">')
    parts.append(f'<p>scenario <code>{e(r.path)}</code>, bag <code>{e(r.bag)}</code>, '
                 f'{r.wall_s:.1f} s</p></section>')
    return '\n'.join(parts)


def html_report(results):
    """The HTML document (str) of a list of `verdicts.ScenarioResult`."""
    e = html.escape
    index = ''.join(f'<tr><td><a href="#{e(r.name)}">{e(r.name)}</a></td>'
                    f'<td class="{r.verdict}">{r.verdict}</td>'
                    f'<td>{e(r.expected_verdict)}</td></tr>' for r in results)
    return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<title>thermal-mgmt test report</title><style>{STYLE}</style></head><body>'
            f'<h1>thermal-mgmt test report</h1><p>{e(summary(results))}</p>'
            '<table><tr><th>scenario</th><th>verdict</th><th>expected</th></tr>'
            f'{index}</table>' + ''.join(_section(r) for r in results) + '</body></html>\n')
