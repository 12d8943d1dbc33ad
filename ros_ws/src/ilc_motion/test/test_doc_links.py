"""Every relative link of the user docs points at a file (and a heading) that exists."""
from __future__ import annotations

from pathlib import Path
import re

ROOT = Path(__file__).resolve().parents[4]
DOCS = [ROOT / 'README.md', ROOT / 'CHANGELOG.md', ROOT / 'benchmarks' / 'README.md',
        *sorted((ROOT / 'docs').glob('*.md')),
        *sorted((ROOT / 'ros_ws' / 'src').glob('*/README.md'))]
_LINK = re.compile(r'\[[^\]]*\]\(([^)\s]+)\)')
_FENCE = re.compile(r'^```.*?^```', re.M | re.S)


def anchors(markdown: str) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to '-'."""
    out = set()
    for line in _FENCE.sub('', markdown).splitlines():
        if line.startswith('#'):
            title = line.lstrip('#').strip().lower()
            out.add(re.sub(r'[^\w\- ]', '', title).replace(' ', '-'))
    return out


def test_relative_links_resolve() -> None:
    broken = []
    for doc in DOCS:
        text = _FENCE.sub('', doc.read_text(encoding='utf-8'))
        for target in _LINK.findall(text):
            if re.match(r'[a-z]+:', target):
                continue                       # http(s), mailto: not checked here
            path, _, anchor = target.partition('#')
            dest = (doc.parent / path).resolve() if path else doc
            if not dest.exists():
                broken.append(f'{doc.relative_to(ROOT)}: {target} (no such file)')
            elif anchor and dest.suffix == '.md' and anchor not in anchors(
                    dest.read_text(encoding='utf-8')):
                broken.append(f'{doc.relative_to(ROOT)}: {target} (no such heading)')
    assert not broken, '\n'.join(broken)
