"""The docs build's griffe extension: Sphinx roles in docstrings become links in the site.

pyclik's docstrings cross-reference with reStructuredText roles (``:func:`~pyclik.x.y```,
``:class:`SerialChain```, ``:meth:`title <target>```), which ``help()`` and editors show as
written but mkdocstrings would print verbatim. This extension, loaded by mkdocs.yml,
rewrites each role into an optional autorefs link: the name as code, linked where the
target is in the API reference, plain code where it is not (a private helper), so that
no role makes the strict build warn. A relative name is resolved in the scope of the object
whose docstring holds it, as Sphinx does.
"""

from __future__ import annotations

import re
from typing import Any

from griffe import Extension, NameResolutionError, Object

ROLE = re.compile(
    r":(?:py:)?(?:mod|func|class|meth|attr|data|exc|obj|const):"
    r"`(?P<short>~?)(?P<text>[^`<]+?)(?:\s*<(?P<target>[^>`]+)>)?`"
)
"""A Sphinx role: ``:kind:`[~]name``` or ``:kind:`title <name>```."""


def _resolve(obj: Object, name: str) -> str:
    """``name`` as a full path from ``obj``'s scope; ``name`` itself if it does not resolve."""
    head, _, rest = name.partition(".")
    scopes = [obj, *([obj.parent] if obj.parent is not None else [])]
    for scope in scopes:
        try:
            resolved = scope.resolve(head)
        except NameResolutionError:
            continue
        return f"{resolved}.{rest}" if rest else resolved
    return name


def rewrite_roles(text: str, obj: Object) -> str:
    """``text`` with every role replaced by an optional autorefs link to its target."""

    def link(match: re.Match[str]) -> str:
        target = (match["target"] or match["text"]).strip()
        title = match["text"].strip()
        if match["short"]:
            title = title.rsplit(".", 1)[-1]
        identifier = target if target.startswith("pyclik") else _resolve(obj, target)
        return f'<autoref identifier="{identifier}" optional><code>{title}</code></autoref>'

    return ROLE.sub(link, text)


class SphinxRoles(Extension):
    """Rewrite the roles of every docstring once the object tree is complete."""

    def on_object(self, *, obj: Object, **kwargs: Any) -> None:
        """Rewrite ``obj``'s docstring in place."""
        if obj.docstring is not None:
            obj.docstring.value = rewrite_roles(obj.docstring.value, obj)
