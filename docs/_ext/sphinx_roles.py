"""A Griffe extension for the API pages: the package's docstrings use Sphinx roles
(``:class:`avservo.ConfigError```, ``:func:`simulate```), which Markdown would print as they
are; this turns each into inline code (``avservo.ConfigError``)."""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|exc|obj):`~?([^`]+)`")


class SphinxRoles(griffe.Extension):
    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = _ROLE.sub(r"`\1`", obj.docstring.value)
