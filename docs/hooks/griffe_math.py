"""A griffe extension: the package's reST math and roles, turned into Markdown for mkdocstrings.

slamedu's docstrings are written for Sphinx-style readers (filterpy's habit):
``:math:`\\theta``` inline, ``.. math::`` display blocks, ``:meth:`name``` cross
references. mkdocstrings renders docstrings as Markdown with the site's
extensions, so this rewrites them, before griffe parses the numpy sections, to

- ``:math:`X``` -> ``$X$`` and ``.. math::`` blocks -> ``$$ ... $$``, which
  pymdownx.arithmatex hands to MathJax (a block with top-level ``&`` alignment
  is wrapped in ``aligned``, as Sphinx does);
- ``:meth:`x```, ``:func:`x```, ``:class:`x``` ... -> inline code;
- bare ``>>>`` examples -> fenced ``pycon`` blocks (Markdown would quote them);
- reST simple tables (``===  ===`` borders) -> Markdown tables.

The docstrings in the package stay as they are (``help()`` still reads well).
"""
from __future__ import annotations

import re

import griffe

_INLINE_MATH = re.compile(r":math:`([^`]+)`")
_ROLE = re.compile(r":(?:py:)?(?:meth|func|class|attr|mod|obj|data|exc|ref|term):`~?([^`]+)`")
_DIRECTIVE = re.compile(r"^(?P<indent>[ \t]*)\.\. math::[ \t]*(?P<rest>.*)$")
_BORDER = re.compile(r"^\s*=+(?:\s+=+)+\s*$")
_DOCTEST_FLAG = re.compile(r"\s*#\s*doctest:.*$")
_ENVIRONMENT = re.compile(r"\\begin\{(\w+\*?)\}.*?\\end\{\1\}", re.DOTALL)


def _display(tex: str) -> str:
    """Wrap multi-line alignment in ``aligned`` unless the block brings its own environment."""
    outside_environments = _ENVIRONMENT.sub("", tex)
    if "&" in outside_environments:
        return "\\begin{aligned}\n" + tex + "\n\\end{aligned}"
    return tex


def _doctests(text: str) -> str:
    """Bare ``>>>`` examples (Markdown would read them as quotes) become fenced ``pycon`` blocks."""
    lines, out, i = text.splitlines(), [], 0
    in_fence = False
    while i < len(lines):
        line = lines[i]
        if line.lstrip().startswith("```"):
            in_fence = not in_fence
        if in_fence or not line.lstrip().startswith(">>>"):
            out.append(line)
            i += 1
            continue
        indent = line[: len(line) - len(line.lstrip())]
        block = []
        while i < len(lines) and lines[i].strip():
            block.append(_DOCTEST_FLAG.sub("", lines[i][len(indent):]))
            i += 1
        out += ["", indent + "```pycon", *(indent + b for b in block), indent + "```", ""]
    return "\n".join(out)


def _table_row(line: str, spans) -> list[str]:
    cells = [line[a:b].strip() for a, b in spans[:-1]] + [line[spans[-1][0]:].strip()]
    return [cell.replace("|", "\\|") for cell in cells]


def _simple_tables(text: str) -> str:
    """reST simple tables (``====  ====`` borders) become Markdown tables.

    Without a header the first row is the header row, in Markdown's sense, kept as data
    by an empty header line.
    """
    lines, out, i = text.splitlines(), [], 0
    while i < len(lines):
        if not _BORDER.match(lines[i]):
            out.append(lines[i])
            i += 1
            continue
        border = lines[i]
        spans = [m.span() for m in re.finditer(r"=+", border)]
        rows, header, j = [], None, i + 1
        while j < len(lines) and not _BORDER.match(lines[j]):
            if lines[j].strip():
                row = _table_row(lines[j], spans)
                if rows and not row[0]:  # an empty first column continues the row above
                    rows[-1] = [f"{a} {b}".strip() for a, b in zip(rows[-1], row)]
                else:
                    rows.append(row)
            j += 1
        if j >= len(lines):  # no closing border: not a table
            out.append(lines[i])
            i += 1
            continue
        if j + 1 < len(lines) and any(_BORDER.match(l) for l in lines[j + 1:j + 50]) and len(rows) == 1:
            header, rows, k = rows[0], [], j + 1  # a header row between the first two borders
            while k < len(lines) and not _BORDER.match(lines[k]):
                if lines[k].strip():
                    rows.append(_table_row(lines[k], spans))
                k += 1
            j = k
        indent = border[: len(border) - len(border.lstrip())]
        head = header or [" "] * len(spans)
        out += ["", indent + "| " + " | ".join(head) + " |", indent + "|" + " --- |" * len(spans)]
        out += [indent + "| " + " | ".join(row) + " |" for row in rows] + [""]
        i = j + 1
    return "\n".join(out)


def convert(text: str) -> str:
    """The docstring ``text`` with reST math and roles as Markdown and arithmatex math."""
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        match = _DIRECTIVE.match(lines[i])
        if not match:
            out.append(lines[i])
            i += 1
            continue
        indent = len(match["indent"].expandtabs())
        block = [match["rest"]] if match["rest"].strip() else []
        i += 1
        while i < len(lines):
            line = lines[i]
            if line.strip() and len(line.expandtabs()) - len(line.expandtabs().lstrip()) <= indent:
                break
            block.append(line)
            i += 1
        body = block
        while body and not body[0].strip():
            body.pop(0)
        while body and not body[-1].strip():
            body.pop()
        margin = min((len(b) - len(b.lstrip()) for b in body if b.strip()), default=0)
        prefix = match["indent"]
        # as in Sphinx, blank lines separate equations (Markdown would end the block there)
        for tex in re.split(r"\n\s*\n", "\n".join(b[margin:] for b in body)):
            out += ["", prefix + "$$", *(prefix + t for t in _display(tex).splitlines()), prefix + "$$", ""]
    text = _simple_tables(_doctests("\n".join(out)))
    text = _INLINE_MATH.sub(lambda m: f"${m[1].strip()}$", text)
    return _ROLE.sub(lambda m: f"`{m[1]}`", text)


class ReSTMath(griffe.Extension):
    """Rewrite every docstring once, when griffe creates the object."""

    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = convert(obj.docstring.value)
