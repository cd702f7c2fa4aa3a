"""The docs match the code: generated tables current, links resolve, README short."""
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / 'README.md'] + sorted((ROOT / 'docs').glob('*.md'))
FRESH_MACHINE = (
    'bash tools/setup_venv.sh && .venv/bin/thermal-mgmt run --controller ff_pid --lockstep '
    '--plot bags/latest_run.png',
    'bash tools/setup_venv.sh && .venv/bin/python -m pytest -q',
)
_FENCE = re.compile(r'^(```|~~~).*?^\1', re.S | re.M)
_CODE = re.compile(r'`[^`\n]*`')
_LINK = re.compile(r'!?\[[^\]]*\]\(([^()\s]+)(?:\s+"[^"]*")?\)')


def _load_generator():
    spec = importlib.util.spec_from_file_location('gen_docs', ROOT / 'tools' / 'gen_docs.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def slug(heading):
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = _CODE.sub(lambda m: m.group(0)[1:-1], heading.strip()).lower()
    text = re.sub(r'[^\w\- ]', '', text)
    return text.replace(' ', '-')


def anchors(path):
    """Every heading anchor of a Markdown file (duplicates numbered as GitHub does)."""
    seen, out = {}, set()
    for line in _FENCE.sub('', path.read_text(encoding='utf-8')).splitlines():
        match = re.match(r'#{1,6}\s+(.*?)\s*#*\s*$', line)
        if match:
            base = slug(match.group(1))
            count = seen.get(base, 0)
            seen[base] = count + 1
            out.add(base if count == 0 else f'{base}-{count}')
    return out


def links(path):
    """The link targets of a Markdown file outside code."""
    text = _CODE.sub('', _FENCE.sub('', path.read_text(encoding='utf-8')))
    return _LINK.findall(text)


def test_slug_follows_github():
    assert slug('Parity with the offline model') == 'parity-with-the-offline-model'
    assert slug('Woschni maps: the combustion side from a cycle model') == \
        'woschni-maps-the-combustion-side-from-a-cycle-model'
    assert slug('Services of the `controller_manager`') == 'services-of-the-controller_manager'


def test_generated_tables_are_current():
    stale = _load_generator().stale_pages(write=False)
    assert not stale, (f'stale generated tables in {[str(p.relative_to(ROOT)) for p in stale]}: '
                       'run `python tools/gen_docs.py`')


@pytest.mark.parametrize('page', PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    broken = []
    for target in links(page):
        if re.match(r'[a-z][a-z0-9+.-]*:', target):       # http:, https:, mailto:
            continue
        file_part, _, anchor = target.partition('#')
        linked = (page.parent / file_part).resolve() if file_part else page
        if not linked.exists():
            broken.append(f'{target}: no file {linked}')
        elif anchor and linked.suffix == '.md' and anchor not in anchors(linked):
            broken.append(f'{target}: no heading #{anchor} in {linked.name}')
    assert not broken, broken


def test_every_page_is_linked_from_the_readme_or_the_index():
    linked = set()
    for page in (ROOT / 'README.md', ROOT / 'docs' / 'index.md'):
        linked |= {(page.parent / t.partition('#')[0]).resolve() for t in links(page)}
    orphans = [p.name for p in PAGES[1:] if p.resolve() not in linked]
    assert not orphans, orphans


def test_readme_is_a_front_door():
    readme = (ROOT / 'README.md').read_text(encoding='utf-8')
    assert len(readme.encode('utf-8')) <= 8 * 1024
    for command in FRESH_MACHINE:
        assert command in readme, command
    assert any(t.endswith('.png') and (ROOT / t).exists() for t in links(ROOT / 'README.md'))


def test_no_diary_in_docs():
    """Performance figures say how they were measured, not when (no "at 05:21")."""
    for page in PAGES:
        text = _FENCE.sub('', page.read_text(encoding='utf-8'))
        assert not re.search(r'\b([01]\d|2[0-3]):[0-5]\d\b', text), page.name
