"""mkdocs hook: the parts of the site that follow the repository instead of mkdocs.yml.

- Every ``lessons/NN_*.py`` becomes a page (mkdocs-jupyter executes and renders
  it); the nav entry ``Lessons: LESSONS`` is replaced by them in order, titled
  by each lesson's first heading. A new lesson needs no edit here.
- The API reference: one page per group of modules, listing the modules that
  exist (``API`` in the nav), so a new estimator module shows up by itself.
- The home page's figure is drawn by ``docs/make_figures.py`` on every build.
- Lesson pages: nbconvert's template emits a MathJax 2 loader with an empty
  ``src`` and a mermaid loader that names a CDN; both go (the site's own
  MathJax 3 typesets the page), and the build fails if any page still loads a
  script, style, font or image from another host.
"""
from __future__ import annotations

import importlib.util
import logging
import os
import re
import sys
import time
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

log = logging.getLogger("mkdocs.hooks.slamedu")

ROOT = Path(__file__).resolve().parents[2]


def _local_module(path: Path):
    """Import a helper of the docs by its file (mkdocs resets sys.path after loading a hook)."""
    if path.stem not in sys.modules:
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[path.stem] = module
        spec.loader.exec_module(module)
    return sys.modules[path.stem]


LESSON_GLOB = "[0-9][0-9]_*.py"

# (page, title, intro, modules): modules are names, or globs of files under slamedu/.
API_GROUPS = [
    ("api/index.md", "The package", "The public names, `import slamedu as se`.", ["slamedu"]),
    ("api/models.md", "Models and geometry",
     "The single source of the maths: motion and sensor models with their Jacobians, and the angle helpers.",
     ["slamedu.models", "slamedu.geometry"]),
    ("api/data.md", "Worlds and data",
     "Scenarios, the simulator, recorded runs (MR.CLAM) with their calibration, and the validated containers "
     "every estimator reads and writes.",
     ["slamedu.scenarios", "slamedu.simulate", "slamedu.datasets", "datasets/*.py", "slamedu.data"]),
    ("api/estimators.md", "Estimators",
     "One module per estimator, in the order of the registry; each takes a `SlamModel` and returns an "
     "`Estimate` from `run(data, initial=None)`.",
     ["REGISTRY"]),
    ("api/building_blocks.md", "Building blocks",
     "The registry, the shared boundary and typed results, the factor graph the smoothers share, and each "
     "family's helpers and references, room by room (filters, smoothers, variational).",
     ["slamedu.estimators", "slamedu.factors", "estimators/*.py", "slamedu.estimators.filters", "estimators/filters/*.py",
      "slamedu.estimators.smoothers", "estimators/smoothers/*.py", "slamedu.estimators.variational",
      "estimators/variational/*.py"]),
    ("api/association.md", "Data association",
     "Who is who: individual and joint compatibility, nearest neighbour, JCBB with the brute force that checks "
     "it, the new-landmark rule and the landmarks' life cycle (it imports no estimator).",
     ["slamedu.association", "association/*.py"]),
    ("api/linalg.md", "The solver core",
     "The SLAM information matrix's structure, its Cholesky factors and selected inversion: the linear algebra "
     "under Gauss-Newton, the Laplace marginals and the structured variational family (it imports no estimator).",
     ["slamedu.linalg", "linalg/*.py"]),
    ("api/metrics.md", "Metrics and plotting", "Errors, consistency (NEES) and the figures of the lessons.",
     ["slamedu.metrics", "slamedu.plotting", "plotting/*.py"]),
    ("api/exercises.md", "Exercise checkers", "The feedback the lessons' exercises give.",
     ["slamedu.exercises", "exercises/lesson*.py"]),
    ("api/tools.md", "Comparisons, benchmarks and the command line",
     "Every estimator side by side, the scaling experiments, and the `slamedu` command.",
     ["slamedu.experiments", "experiments/*.py", "cli.py"]),
    ("api/validation.md", "Input validation", "The checks behind the clear error messages.",
     ["slamedu.validation"]),
]

_API_PAGES: list[tuple[str, str, str]] = []
_NOTEBOOKS: set[str] = set()  # lessons whose paired .ipynb ships with this build
_TITLE = re.compile(r"^#\s+(.+?)\s*$", re.MULTILINE)


def lessons() -> list[Path]:
    return sorted((ROOT / "lessons").glob(LESSON_GLOB))


def lesson_title(path: Path) -> str:
    """The first markdown heading of the lesson (``# Lesson 1 — The world``)."""
    import jupytext

    for cell in jupytext.read(path).cells:
        if cell.cell_type == "markdown":
            match = _TITLE.search(cell.source)
            if match:
                return match[1]
    return path.stem.replace("_", " ")


THEORY_FIRST = ("theory/index.md", "theory/models.md")


def theory_pages() -> list[str]:
    """The overview and the models, then each estimator's page in the registry's order, then the rest."""
    from slamedu.estimators import registry

    pages = [*THEORY_FIRST, *(spec.theory for spec in registry.specs() if spec.theory)]
    pages += [f"theory/{p.name}" for p in sorted((ROOT / "docs" / "theory").glob("*.md"))]
    return [page for page in dict.fromkeys(pages) if (ROOT / "docs" / page).exists()]


def theory_title(page: str) -> str:
    """The page's first heading, or "Overview" for the section's index."""
    if page.endswith("index.md"):
        return "Overview"
    match = _TITLE.search((ROOT / "docs" / page).read_text())
    return match[1].split(":")[0] if match else Path(page).stem.replace("_", " ")


def estimator_modules() -> list[str]:
    """The modules that registered an estimator, in the registry's order (each once)."""
    from slamedu.estimators import registry

    return list(dict.fromkeys(spec.module for spec in registry.specs()))


def estimator_table() -> str:
    """The home page's table of estimators, from the registry."""
    from slamedu.estimators import registry

    rows = ["| name | kind | what it is |", "| --- | --- | --- |"]
    for spec in registry.specs():
        name = f"`se.{spec.public_name}`" if spec.public_name else ""
        rows.append(f"| `{spec.name}` {name} | {spec.kind} | {spec.summary} |")
    return "\n".join(rows)


def _module_names(spec: str) -> list[str]:
    """``slamedu.x`` stays as it is; a glob under slamedu/ lists the files that exist now;
    ``REGISTRY`` lists the estimator modules."""
    if spec == "REGISTRY":
        return estimator_modules()
    if not spec.endswith(".py"):
        return [spec]
    names = []
    for path in sorted((ROOT / "slamedu").glob(spec)):
        if path.name == "__init__.py":
            continue
        names.append(".".join(("slamedu", *path.relative_to(ROOT / "slamedu").with_suffix("").parts)))
    return names


def _public_names(rendered: set[str]) -> list[str]:
    """A table of ``slamedu.__all__``: each name, where it is documented, its first docstring line."""
    import inspect
    import types

    import slamedu
    convert = _local_module(ROOT / "docs" / "hooks" / "griffe_math.py").convert

    rows = ["| name | what it is |", "| --- | --- |"]
    for name in sorted(slamedu.__all__, key=str.lower):
        try:
            obj = getattr(slamedu, name)
        except ModuleNotFoundError as error:  # an estimator exported before its module is written
            if not (error.name or "").startswith("slamedu."):
                raise
            log.info("API table: %s skipped, %s does not exist yet", name, error.name)
            continue
        if isinstance(obj, types.ModuleType):
            identifier, module = obj.__name__, obj.__name__
        else:
            module = getattr(obj, "__module__", "")
            identifier = f"{module}.{getattr(obj, '__qualname__', name)}"
        label = f"`se.{name}`"
        cell = f"[{label}][{identifier}]" if module in rendered else label
        summary = (inspect.getdoc(obj) or "").strip().split("\n\n")[0]  # the first paragraph
        summary = convert(" ".join(summary.split())).replace("|", "\\|")
        rows.append(f"| {cell} | {summary} |")
    return rows


def api_pages() -> list[tuple[str, str, str]]:
    """``(page, title, markdown)`` for every group that has at least one module."""
    groups, rendered = [], set()
    for page, title, intro, specs in API_GROUPS:
        modules = [name for spec in specs for name in _module_names(spec)]
        # each module once, on the first page that names it
        modules = [name for name in dict.fromkeys(modules) if name not in rendered
                   and importlib.util.find_spec(name) is not None]
        rendered |= set(modules)
        if modules:
            groups.append((page, title, intro, modules))
    # a module no group names still gets documented, on a page of its own group
    others = [name for name in _module_names("*.py") + _module_names("*/*.py") if name not in rendered
              and not any(part.startswith("_") for part in name.split("."))]
    if others:
        groups.append(("api/other.md", "Other modules", "Modules not yet filed in a group above.", others))
        rendered |= set(others)
    pages = []
    for page, title, intro, modules in groups:
        body = [f"# {title}", "", intro, ""]
        for name in modules:
            options = ["    options:", "      members: false"] if name == "slamedu" else []
            body += [f"::: {name}", *options, ""]
            if name == "slamedu":
                body += ["## Public names", "", *_public_names(rendered), ""]
        pages.append((page, title, "\n".join(body)))
    return pages


def _site_kernels():
    """The environment of the kernels that execute the lessons for the site.

    ``SLAMEDU_STATIC=1``: the lessons' sliders stay away (a page cannot run them; the static
    figure is there). A temporary IPython profile runs ``site_kernel_startup.py`` at kernel
    start: figures get their title as alt text, and matplotlib's warnings stay off the page.
    """
    import shutil
    import tempfile

    os.environ["SLAMEDU_STATIC"] = "1"
    profile = Path(tempfile.mkdtemp(prefix="slamedu-site-ipython-"))
    startup = profile / "profile_default" / "startup"
    startup.mkdir(parents=True)
    shutil.copy(ROOT / "docs" / "hooks" / "site_kernel_startup.py", startup / "00-slamedu-site.py")
    os.environ["IPYTHONDIR"] = str(profile)


def on_config(config):
    # The lessons' kernels inherit this process's environment: figures must come back as
    # inline PNGs (a shell's MPLBACKEND=Agg would show none).
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    _site_kernels()
    _API_PAGES[:] = api_pages()  # once per build, for the nav here and the files below
    nav = []
    for entry in config["nav"]:
        key, value = next(iter(entry.items())) if isinstance(entry, dict) else (None, entry)
        if value == "LESSONS":
            entry = {key: [{lesson_title(p): f"lessons/{p.name}"} for p in lessons()]}
        elif value == "API":
            entry = {key: [{title: page} for page, title, _ in _API_PAGES]}
        elif value == "THEORY":
            entry = {key: [{theory_title(page): page} for page in theory_pages()]}
        nav.append(entry)
    config["nav"] = nav
    return config


@event_priority(100)  # before mkdocs-jupyter's on_files, which wraps the lesson files
def on_files(files, config):
    # Plain Files rooted at the repository (not File.generated): mkdocs-jupyter's wrapper
    # recomputes abs_src_path from src_dir and src_uri, which a generated file lacks.
    _NOTEBOOKS.clear()
    for path in lessons():
        notebook = path.with_suffix(".ipynb")  # the paired notebook, to download from the page
        if notebook.exists():
            _NOTEBOOKS.add(f"lessons/{path.name}")
        for source in (path, notebook) if notebook.exists() else (path,):
            files.append(File(f"lessons/{source.name}", src_dir=str(ROOT), dest_dir=config["site_dir"],
                              use_directory_urls=config["use_directory_urls"]))
    for page, _, markdown in _API_PAGES:
        files.append(File.generated(config, page, content=markdown))

    make_figures = _local_module(ROOT / "docs" / "make_figures.py")
    for name, png in make_figures.figures().items():
        files.append(File.generated(config, name, content=png))
    return files


_STARTED: dict[str, float] = {}
ESTIMATOR_TABLE = "<!-- ESTIMATORS: the hook writes the registry's table here -->"


def on_page_markdown(markdown, page, config, files):
    if ESTIMATOR_TABLE in markdown:
        markdown = markdown.replace(ESTIMATOR_TABLE, estimator_table())
    return markdown


def on_pre_page(page, config, files):
    _STARTED[page.file.src_uri] = time.perf_counter()
    return page


def on_page_content(html, page, config, files):
    if page.file.src_uri.startswith("lessons/") and page.file.src_uri in _STARTED:
        mode = "fast mode" if os.environ.get("SLAMEDU_FAST") == "1" else "full"
        log.info("%s executed and rendered in %.1f s (%s)", page.file.src_uri,
                 time.perf_counter() - _STARTED[page.file.src_uri], mode)
    return html


_EMPTY_SCRIPT = re.compile(r'<script src="">\s*</script>')
_MATHJAX2_CONFIG = re.compile(r'<script type="text/x-mathjax-config">.*?</script>', re.DOTALL)
_MERMAID = re.compile(r'<script type="module">(?:(?!</script>).)*?mermaid(?:(?!</script>).)*?</script>', re.DOTALL)
_EXTERNAL = re.compile(
    r"""<(?:script|link|img|iframe|source|audio|video)\b[^>]*?\b(?:src|href)\s*=\s*["']?(?:https?:)?//"""
    r"""|url\(\s*["']?(?:https?:)?//|@import\s+["']?(?:https?:)?//""",
    re.IGNORECASE,
)


def _run_note(notebook: str) -> str:
    """The two commands that open this lesson on the student's own machine."""
    return ('<div class="admonition tip lesson-run"><p class="admonition-title">Run this lesson yourself</p>'
            "<p>In a clone of the repository: <code>make lab</code> opens JupyterLab on <code>lessons/</code> "
            f"(open <code>{notebook}</code>). With your own Jupyter: <code>make kernel</code>, then open "
            f"<code>lessons/{notebook}</code> and pick the kernel “Python 3 (slamedu)”.</p></div>")


_LIGHTBOX_COPY = re.compile(r'(<a\b[^>]*class="glightbox"[^>]*?)href="data:[^"]*"')
_LIGHTBOX_INIT = '<script id="init-glightbox">'
_LIGHTBOX_HREF = ("<script>/* the zoom link takes the image's own data URI (not a second copy in the page) */"
                  "document.querySelectorAll('a.glightbox[href=\"#zoom\"]').forEach(function (a) {"
                  "var img = a.querySelector('img'); if (img) { a.setAttribute('href', img.src); } });</script>")


def _lightbox_without_copies(output: str) -> str:
    """glightbox copies each image's src into its link: for data URIs that doubles the page. Link by script."""
    if _LIGHTBOX_INIT not in output:
        return output
    output = _LIGHTBOX_COPY.sub(lambda m: m[1] + 'href="#zoom"', output)
    return output.replace(_LIGHTBOX_INIT, _LIGHTBOX_HREF + _LIGHTBOX_INIT, 1)


def _glossary_links(output: str) -> str:
    """Lessons link the glossary as ``../docs/glossary.md#term`` (a file Jupyter opens); on the site it is a page."""
    return output.replace('href="../docs/glossary.md', 'href="../glossary.html')


@event_priority(-100)  # after the plugins (glightbox's scripts are in the page by then), so the check sees all
def on_post_page(output, page, config):
    output = _lightbox_without_copies(output)
    if page.file.src_uri.startswith("lessons/"):
        output = _glossary_links(output)
        output = _EMPTY_SCRIPT.sub("", output)
        output = _MATHJAX2_CONFIG.sub("", output)
        output = _MERMAID.sub("", output)
        if page.file.src_uri in _NOTEBOOKS:
            name = Path(page.file.src_uri).with_suffix(".ipynb").name
            link = (f'<p class="lesson-download"><a href="{name}" download>'
                    f"Download this lesson as a notebook ({name})</a></p>") + _run_note(name)
            # right under the lesson's title (the first heading of the notebook)
            start = output.find('<div class="jupyter-wrapper">')
            end = output.find("</h1>", start)
            if start >= 0 and end >= 0:
                end += len("</h1>")
                output = output[:end] + link + output[end:]
    external = _EXTERNAL.search(output)
    if external:
        start = max(external.start() - 80, 0)
        raise PluginError(
            f"{page.file.src_uri}: loads something from another host, the site must work offline: "
            f"...{output[start:external.end() + 80]}..."
        )
    return output
