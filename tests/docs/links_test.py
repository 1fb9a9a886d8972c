#!/usr/bin/env python3
"""ctest docs/links: every relative link in the repository's markdown files
(README.md, the module READMEs beside the code, scripts/PERFORMANCE.md, ...)
points at a file or folder that exists, and a '#fragment' at a heading of the
markdown file it names (GitHub's anchors: lower case, punctuation dropped,
spaces to '-', '-1', '-2', ... for repeats).

Links inside fenced code blocks and `code spans` are not links. Absolute
URLs (http:, https:, mailto:) are not checked: nothing here reaches the
network.

Usage: links_test.py [--root DIR]   (default: the source tree holding this file)
Exit status 0 when every link resolves; 1 with one line per broken link,
'FILE:LINE: link TARGET: why'. Before the real tree it checks itself on a
small tree with a known broken link, so a checker that finds nothing fails.
"""
import argparse
import os
import re
import sys
import tempfile

LINK = re.compile(r'!?\[(?:[^\]\\]|\\.)*\]\(\s*<?([^)\s>]+)>?(?:\s+"[^"]*")?\s*\)')
SKIP_DIRS = {'.git', 'build', 'node_modules', 'corpus'}


def markdown_files(root):
    for top, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d not in SKIP_DIRS and not d.startswith('build'))
        for f in sorted(files):
            if f.endswith('.md'):
                yield os.path.join(top, f)


def prose_lines(text):
    """(line number, line) of the lines outside fenced code blocks."""
    fence = None
    for n, line in enumerate(text.split('\n'), 1):
        s = line.lstrip()
        if fence is None and s.startswith(('```', '~~~')):
            fence = s[:3]
        elif fence is not None:
            if s.startswith(fence):
                fence = None
        else:
            yield n, line


def check(root):
    errors = []
    cache = {}
    for md in markdown_files(root):
        with open(md, encoding='utf-8') as f:
            text = f.read()
        for n, line in prose_lines(text):
            # Drop code spans, but keep the link text of links around them.
            prose = re.sub(r'(`+)(.+?)\1', 'code', line)
            for m in LINK.finditer(prose):
                target = m.group(1)
                if re.match(r'^[a-z][a-z0-9+.-]*:', target):
                    continue
                where = f'{os.path.relpath(md, root)}:{n}: link {target}'
                path, _, frag = target.partition('#')
                dest = md if not path else os.path.normpath(os.path.join(os.path.dirname(md), path))
                if not os.path.exists(dest):
                    errors.append(f'{where}: {os.path.relpath(dest, root)} does not exist')
                    continue
                if not os.path.realpath(dest).startswith(os.path.realpath(root) + os.sep):
                    errors.append(f'{where}: points outside the source tree')
                    continue
                if frag and dest.endswith('.md'):
                    if dest not in cache:
                        cache[dest] = heading_anchors(dest)
                    if frag not in cache[dest]:
                        errors.append(f'{where}: no heading #{frag} in {os.path.relpath(dest, root)}')
    return errors


def heading_anchors(path):
    seen, out = {}, set()
    with open(path, encoding='utf-8') as f:
        text = f.read()
    for _, line in prose_lines(text):
        m = re.match(r'\s{0,3}#{1,6}\s+(.*?)\s*#*\s*$', line)
        if not m:
            continue
        heading = re.sub(r'\[([^\]]*)\]\([^)]*\)', r'\1', m.group(1))
        slug = re.sub(r'[^\w\- ]', '', heading.replace('`', '').lower()).replace(' ', '-')
        k = seen.get(slug, 0)
        seen[slug] = k + 1
        out.add(slug if k == 0 else f'{slug}-{k}')
    return out


def self_test():
    """The checker on a tree with one good and three broken links."""
    with tempfile.TemporaryDirectory() as top:
        d = os.path.join(top, 'repo')
        os.makedirs(os.path.join(d, 'mod'))
        with open(os.path.join(top, 'outside.md'), 'w'):
            pass
        with open(os.path.join(d, 'README.md'), 'w') as f:
            f.write('# Top\n\n## The `seed` paper\n\nSee [mod](mod/README.md#usage), '
                    '[seed](#the-seed-paper), [gone](mod/gone.md),\n[bad anchor](mod/README.md#nope) '
                    'and [up](../outside.md).\n\n```\n[not a link](nowhere.md)\n```\n'
                    '`[nor this](nowhere.md)` [web](https://example.org/x)\n')
        with open(os.path.join(d, 'mod', 'README.md'), 'w') as f:
            f.write('# Mod\n\n## Usage\n\nBack to [the top](../README.md).\n')
        errors = check(d)
    want = ['README.md:5: link mod/gone.md', 'README.md:6: link mod/README.md#nope',
            'README.md:6: link ../outside.md']
    got = [e.split(': ', 1)[0] + ': ' + e.split(': ', 2)[1] for e in errors]
    if sorted(got) != sorted(want):
        print('links_test: the checker itself is wrong:\n  want ' + '\n       '.join(want) +
              '\n  got  ' + '\n       '.join(errors or ['nothing']))
        return False
    return True


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--root', default=os.path.dirname(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__)))))
    args = ap.parse_args()
    if not self_test():
        return 1
    root = os.path.abspath(args.root)
    errors = check(root)
    for e in errors:
        print(e)
    files = sum(1 for _ in markdown_files(root))
    if errors:
        print(f'links_test: {len(errors)} broken link(s) in {files} markdown files')
        return 1
    print(f'links_test: every relative link of {files} markdown files resolves')
    return 0


if __name__ == '__main__':
    sys.exit(main())
