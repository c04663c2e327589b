"""The training options page, generated from the options' one declaration
(``evosafe.config.SECTIONS``), so it cannot fall behind the code: between ``<!-- options -->``
and ``<!-- /options -->`` in ``docs/options.md`` stands one table per section (option, default
with the task and algorithm presets, limits, help; the command-line flag is the name with ``-``
for ``_``). The table is committed, so the page reads on a code host too; the MkDocs hook writes
it afresh into the site, and ``python mkdocs_hooks.py`` rewrites the committed page (a test
checks that they agree).
Also: the docstrings' Sphinx roles rendered as the code they name (:func:`on_page_content`)."""

from __future__ import annotations

import dataclasses
import html
import os
import re

BEGIN, END = "<!-- options -->", "<!-- /options -->"
PAGE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "docs", "options.md")


def _cell(text) -> str:
    """A table cell: HTML escaped (``<algo>`` stays visible) and pipes kept inside the cell."""
    return html.escape(str(text), quote=False).replace("|", "\\|")


def table() -> str:
    from evosafe.config import ALGO_PRESETS, ENV_PRESETS, SECTIONS, limit_text

    out = []
    for title, cls in SECTIONS.items():
        out += [f"## {title}", "", (cls.__doc__ or "").strip(), "",
                "| option | default | limits | what it does |", "|---|---|---|---|"]
        for f in dataclasses.fields(cls):
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            presets = [f"{key}: `{p[f.name]!r}`" for key, p in (*ENV_PRESETS.items(), *ALGO_PRESETS.items())
                       if f.name in p]
            shown = f"`{default!r}`" + (f" ({'; '.join(presets)})" if presets else "")
            cells = [f"`{f.name}`", shown, _cell(limit_text(f.metadata)), _cell(f.metadata.get("help", ""))]
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out).rstrip("\n")


def with_table(markdown: str) -> str:
    """``markdown`` with the generated table between the markers (after ``BEGIN`` if no ``END``)."""
    if BEGIN not in markdown:
        return markdown
    head, rest = markdown.split(BEGIN, 1)
    tail = rest.split(END, 1)[1] if END in rest else "\n"
    return f"{head}{BEGIN}\n{table()}\n{END}{tail}"


def on_page_markdown(markdown, page, config, files):
    return with_table(markdown)


# The docstrings cross-reference in Sphinx's roles (``:func:`~evosafe.envs.make_env```), which read
# well in the source and in ``help()``; mkdocstrings renders them as code after a literal role.
_ROLE = re.compile(r":(?:func|class|meth|mod|data|attr|exc|obj):<code>(~?)([^<]+)</code>")


def _unrole(match) -> str:
    short, target = match.group(1), match.group(2)
    return f"<code>{target.rsplit('.', 1)[-1] if short else target}</code>"


def on_page_content(html_text, page, config, files):
    """The API page's Sphinx roles as the code they name (``~`` keeps the last name only)."""
    return _ROLE.sub(_unrole, html_text)


if __name__ == "__main__":
    with open(PAGE, encoding="utf-8") as fh:
        text = fh.read()
    new = with_table(text)
    if new != text:
        with open(PAGE, "w", encoding="utf-8") as fh:
            fh.write(new)
    print(f"{PAGE}: {'rewritten' if new != text else 'up to date'}")
