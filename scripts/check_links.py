#!/usr/bin/env python3
"""Check that every relative link and #anchor in README.md and docs/src/**/*.md resolves.

- A relative link must name a file or folder that exists, relative to the file that links
  (links with a scheme, such as http:, https:, mailto:, are not checked).
- An anchor (`page.md#anchor`, or `#anchor` within the page) must be one that GitHub and mdBook
  generate from the target page's headings: the heading's text, lowercased, spaces turned into
  '-', every character that is not a letter, a digit, '-' or '_' removed; a repeated heading
  gets -1, -2, … ; an explicit `{#id}` after a heading is its id. Anchors are checked only in
  Markdown targets.
- Links inside code spans and fenced code blocks are not links.

Usage: python3 scripts/check_links.py [ROOT]   (default: the repository holding this script)
Exit 0 when every link resolves; 1 with a list of `file:line: link (why)` otherwise.
Standard library only.
"""
import os
import re
import sys
from urllib.parse import unquote

FENCE = re.compile(r"^\s{0,3}(`{3,}|~{3,})")
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
EXPLICIT_ID = re.compile(r"\s*\{#([^}\s]+)[^}]*\}\s*$")
SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
# Inline links and images: [text](target "title") or ![alt](<target>).
INLINE = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*(<[^>]*>|[^()\s]*(?:\([^()\s]*\)[^()\s]*)*)(?:\s+(?:\"[^\"]*\"|'[^']*'|\([^)]*\)))?\s*\)")
# Reference definitions: [label]: target
REFDEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*(<[^>]*>|\S+)")
# HTML attributes.
HTML = re.compile(r"""<(?:a|img)\b[^>]*?\b(?:href|src)\s*=\s*["']([^"']*)["']""", re.I)


def strip_code_spans(line):
    """The line with every code span blanked out (so that links inside code are ignored)."""
    out, i = [], 0
    while i < len(line):
        if line[i] == "`":
            j = i
            while j < len(line) and line[j] == "`":
                j += 1
            ticks = line[i:j]
            end = line.find(ticks, j)
            if end < 0:
                out.append(line[i:j])
                i = j
                continue
            out.append(" " * (end + len(ticks) - i))
            i = end + len(ticks)
        else:
            out.append(line[i])
            i += 1
    return "".join(out)


def heading_text(raw):
    """A heading's text as rendered: links and images by their text, no code ticks, emphasis
    or HTML tags."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", raw)
    text = re.sub(r"<[^>]+>", "", text)
    text = text.replace("`", "")
    text = re.sub(r"(\*\*|__)(.+?)\1", r"\2", text)
    text = re.sub(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])", r"\1", text)
    return text


def slug(text):
    out = []
    for ch in text.strip().lower():
        if ch.isalnum() or ch in "-_":
            out.append(ch)
        elif ch.isspace():
            out.append("-")
    return "".join(out)


def lines_outside_fences(path):
    """(line number, line) for every line outside fenced code blocks."""
    fence = None
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            line = line.rstrip("\n")
            m = FENCE.match(line)
            if fence:
                if m and m.group(1)[0] == fence[0] and len(m.group(1)) >= len(fence):
                    fence = None
                continue
            if m:
                fence = m.group(1)
                continue
            yield n, line


_anchors = {}


def anchors(path):
    """The anchors GitHub and mdBook give the headings of a Markdown file."""
    if path not in _anchors:
        seen, ids = {}, set()
        for _, line in lines_outside_fences(path):
            m = HEADING.match(line)
            if not m:
                continue
            raw = m.group(2)
            explicit = EXPLICIT_ID.search(raw)
            if explicit:
                ids.add(explicit.group(1))
                continue
            base = slug(heading_text(raw))
            k = seen.get(base, 0)
            seen[base] = k + 1
            ids.add(base if k == 0 else f"{base}-{k}")
        _anchors[path] = ids
    return _anchors[path]


def links(path):
    """(line number, target) of every link in a Markdown file."""
    for n, line in lines_outside_fences(path):
        text = strip_code_spans(line)
        for m in INLINE.finditer(text):
            yield n, m.group(1)
        m = REFDEF.match(text)
        if m:
            yield n, m.group(1)
        for m in HTML.finditer(text):
            yield n, m.group(1)


def check(path, root):
    broken = []
    for n, target in links(path):
        target = target.strip()
        if target.startswith("<") and target.endswith(">"):
            target = target[1:-1]
        if not target or SCHEME.match(target) or target.startswith("//"):
            continue
        file_part, _, anchor = target.partition("#")
        file_part = unquote(file_part.split("?", 1)[0])
        if file_part:
            if file_part.startswith("/"):
                dest = os.path.normpath(os.path.join(root, file_part.lstrip("/")))
            else:
                dest = os.path.normpath(os.path.join(os.path.dirname(path), file_part))
            if not os.path.exists(dest):
                broken.append((n, target, "no such file"))
                continue
        else:
            dest = path
        if anchor and dest.endswith(".md") and os.path.isfile(dest):
            if unquote(anchor) not in anchors(dest):
                broken.append((n, target, f"no heading gives #{anchor} in {os.path.relpath(dest, root)}"))
    return broken


def main():
    root = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else
                           os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    files = [os.path.join(root, "README.md")]
    for d, _, names in os.walk(os.path.join(root, "docs", "src")):
        files += [os.path.join(d, x) for x in names if x.endswith(".md")]
    failures = 0
    count = 0
    for path in sorted(f for f in files if os.path.isfile(f)):
        count += 1
        for n, target, why in check(path, root):
            print(f"{os.path.relpath(path, root)}:{n}: {target} ({why})")
            failures += 1
    if failures:
        print(f"{failures} broken link(s) in {count} file(s)", file=sys.stderr)
        return 1
    print(f"all links resolve ({count} files)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
