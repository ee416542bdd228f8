"""MkDocs hooks (mkdocs.yml ``hooks:``): the generated parts of the site, made at build time from the code.

- The API reference needs the package as Python imports it: ``quadsim.envs``, ``quadsim.agents`` and
  ``quadsim.assets`` live in the top-level folders ``envs``, ``agents`` and ``assets`` (pyproject.toml's
  ``package-dir``), which mkdocstrings cannot map, so :func:`on_config` lays out ``out/docs-src/quadsim`` as the
  package's layout, copied from the sources at each build.
- ``<!-- gen:api PACKAGE -->`` in a page becomes the package's docstring and one ``::: PACKAGE.MODULE`` section per
  public module of its folder (so a new module is documented without editing a page).
- ``<!-- gen:cli -->`` in a page becomes the ``--help`` of every ``quadsim`` command (:mod:`gen_cli`), and
  ``<!-- gen:envs -->`` the registered ids with their spaces (:mod:`gen_envs`).
- The pictures in ``assets/generated/`` come from ``QUADSIM_DOCS_ASSETS`` (default ``out/docs-assets``): the
  figures that :mod:`gen_figures` draws there when they are missing, and the web viewer's screenshot that the
  browser test saves there (``make docs`` runs it when the file is missing).
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import sys
from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))

import gen_cli  # noqa: E402
import gen_envs  # noqa: E402
import gen_figures  # noqa: E402

log = logging.getLogger("mkdocs.hooks.quadsim")
SOURCES = ROOT / "out" / "docs-src"
#: Subpackages that pyproject.toml maps from a top-level folder.
MAPPED = {"envs": "envs", "agents": "agents", "assets": "assets"}
SCREENSHOT = "rerun-web-viewer.png"


def _assets() -> Path:
    return Path(os.environ.get("QUADSIM_DOCS_ASSETS", ROOT / "out" / "docs-assets")).resolve()


def _mirror(folder: Path, target: Path) -> None:
    """``folder`` as a copy of the ``.py`` files of the package ``target`` (made anew at each build; Griffe resolves
    links to their real paths, which are outside the search path, so copies it is)."""
    folder.mkdir(parents=True, exist_ok=True)
    for entry in target.iterdir():
        if entry.is_dir() and (entry / "__init__.py").is_file():
            _mirror(folder / entry.name, entry)
        elif entry.suffix == ".py":
            shutil.copy2(entry, folder / entry.name)


@event_priority(100)  # First: mkdocstrings' Python handler globs its ``paths`` when it is made, in its own on_config.
def on_config(config, **kwargs):
    shutil.rmtree(SOURCES, ignore_errors=True)
    package = SOURCES / "quadsim"
    _mirror(package, ROOT / "quadsim")
    for name, folder in MAPPED.items():
        _mirror(package / name, ROOT / folder)
    return config


def on_pre_build(config, **kwargs):
    made = gen_figures.make(_assets())
    if made:
        log.info("drew %s into %s", ", ".join(made), _assets())


def on_files(files, config, **kwargs):
    assets = _assets()
    if not (assets / SCREENSHOT).is_file():
        log.warning(
            "%s is missing from %s: the browser test saves it (make docs runs it; it needs Chromium and "
            "tesseract-ocr: apt-get install chromium tesseract-ocr)", SCREENSHOT, assets,
        )  # fmt: skip
    for path in sorted(assets.glob("*.png")):
        files.append(File.generated(config, f"assets/generated/{path.name}", abs_src_path=str(path)))
    return files


def _api(package: str) -> str:
    """The package's docstring, then each public module's section (:func:`on_page_markdown`)."""
    folder = SOURCES.joinpath(*package.split("."))
    modules = sorted(p.stem for p in folder.glob("*.py") if not p.stem.startswith("_"))
    parts = [f"::: {package}\n    options:\n      members: false\n      show_root_heading: false\n"]
    parts += [f"::: {package}.{module}\n" for module in modules]
    return "\n".join(parts)


def on_page_markdown(markdown, page, config, files, **kwargs):
    for package in re.findall(r"<!-- gen:api ([\w.]+) -->", markdown):
        markdown = markdown.replace(f"<!-- gen:api {package} -->", _api(package))
    if "<!-- gen:cli -->" in markdown:
        markdown = markdown.replace("<!-- gen:cli -->", gen_cli.markdown())
    if "<!-- gen:envs -->" in markdown:
        markdown = markdown.replace("<!-- gen:envs -->", gen_envs.markdown())
    return markdown
