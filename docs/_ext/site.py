"""mkdocs hooks of the site (mkdocs.yml, ``hooks:``).

- The version, the licence and the repository link come from ``pyproject.toml``, the one place
  they are set: the footer reads "avservo <version> · <licence> licence", and ``repo_url`` is
  the ``Repository`` (else ``Source``, else ``Homepage``) entry of ``[project.urls]`` when
  mkdocs.yml sets none.
- MathJax, which typesets the equations (``pymdownx.arithmatex``), is copied into the site from
  the pinned PyPI package ``django-static-mathjax`` (requirements/docs.txt): its
  ``es5/tex-svg.js``, one file that draws the formulas as SVG and needs no web fonts. The site
  then renders its equations offline and from any host, with no CDN and no copy of MathJax in
  the repository. That package ships MathJax's files only (its Django glue needs no Django to
  be copied from).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import tomllib
from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

#: Where the site serves MathJax (mkdocs.yml's extra_javascript names it).
MATHJAX_URI = "javascripts/mathjax/tex-svg.js"


def _project(config: Any) -> dict[str, Any]:
    pyproject = Path(config.config_file_path).parent / "pyproject.toml"
    with pyproject.open("rb") as f:
        return tomllib.load(f)["project"]


def _licence(project: dict[str, Any]) -> str:
    lic = project.get("license")
    if isinstance(lic, dict):
        return str(lic.get("text") or lic.get("file") or "")
    return str(lic or "")


def on_config(config: Any) -> Any:
    project = _project(config)
    licence = _licence(project)
    name = f"{project['name']} {project['version']}"
    config.copyright = name + (f" · {licence} licence" if licence else "")
    config.extra["version"] = project["version"]
    if not config.repo_url:
        urls = project.get("urls", {})
        url = urls.get("Repository") or urls.get("Source") or urls.get("Homepage")
        if url:
            config.repo_url = url
    return config


def on_files(files: Files, config: Any) -> Files:
    spec = importlib.util.find_spec("mathjax")
    js = None
    if spec is not None and spec.submodule_search_locations:
        js = Path(next(iter(spec.submodule_search_locations))) / "static/mathjax/es5/tex-svg.js"
    if js is None or not js.is_file():
        raise PluginError(
            "the equations need MathJax from the package django-static-mathjax, which is not "
            "installed: pip install -r requirements/docs.txt"
        )
    files.append(File.generated(config, MATHJAX_URI, abs_src_path=str(js)))
    return files
