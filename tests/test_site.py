"""The documentation site's hooks (docs/_ext/site.py): the footer's version and licence and the
repository link come from pyproject.toml, and MathJax is served from the site."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parent.parent
mkdocs = pytest.importorskip("mkdocs")


def _site():
    spec = importlib.util.spec_from_file_location("avservo_site_hooks", ROOT / "docs/_ext/site.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _config(path: Path, repo_url=None):
    return SimpleNamespace(config_file_path=str(path), copyright=None, extra={}, repo_url=repo_url)


def test_the_footer_gives_the_version_and_licence_of_pyproject():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    cfg = _site().on_config(_config(ROOT / "mkdocs.yml"))
    assert cfg.copyright.startswith(f"avservo {project['version']}")
    assert "MIT licence" in cfg.copyright
    assert cfg.extra["version"] == project["version"]


def test_the_repository_link_comes_from_the_project_urls(tmp_path):
    (tmp_path / "pyproject.toml").write_text(
        '[project]\nname = "x"\nversion = "1.2"\nlicense = "BSD-3-Clause"\n'
        '[project.urls]\nHomepage = "https://example.org"\nRepository = "https://example.org/x.git"\n'
    )
    site = _site()
    cfg = site.on_config(_config(tmp_path / "mkdocs.yml"))
    assert cfg.repo_url == "https://example.org/x.git" and cfg.copyright == "x 1.2 · BSD-3-Clause licence"
    # a repo_url set in mkdocs.yml wins
    assert site.on_config(_config(tmp_path / "mkdocs.yml", "https://mine")).repo_url == "https://mine"


def test_the_built_site_serves_mathjax_typesets_the_equations_and_opens_the_figures(tmp_path):
    """A build of the site (as CI's mkdocs build --strict): MathJax in the site, loaded after its
    settings by the equations page, every equation there wrapped for it, and the figures linked
    to their full-size image (the lightbox)."""
    pytest.importorskip("mathjax", reason="django-static-mathjax (requirements/docs.txt) not installed")
    pytest.importorskip("mkdocs_glightbox", reason="mkdocs-glightbox (requirements/docs.txt) not installed")
    import re
    import subprocess
    import sys

    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "--site-dir", str(site)],
        cwd=ROOT, check=True, env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"},
    )  # fmt: skip
    js = site / _site().MATHJAX_URI
    assert js.stat().st_size > 1_000_000 and b"MathJax" in js.read_bytes()
    page = (site / "equations" / "index.html").read_text()
    scripts = re.findall(r'<script src="([^"]+)"', page)
    assert scripts.index("../javascripts/mathjax.js") < scripts.index("../" + _site().MATHJAX_URI)
    source = (ROOT / "docs" / "equations.md").read_text()
    display = source.count("$$") // 2
    assert display >= 2 and page.count('<div class="arithmatex">') == display
    assert page.count('<span class="arithmatex">') >= 40  # the inline equations of the tables
    realistic = (site / "tutorial-realistic" / "index.html").read_text()
    assert re.search(r'<a class="glightbox"[^>]*href="../compare_paths_realistic.png"', realistic)
