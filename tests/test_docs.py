"""The documentation: the mkdocs site builds in strict mode, every relative link in the
README and the docs resolves to a file of the repository, and the user-facing text
speaks of the software only (no words of the development process).

Fast (no jax import here; the site build imports the package for the CLI reference).
Anchors inside docs/ are checked by the strict build (mkdocs.yml, `validation`); the
README's own anchors are checked here.
"""

import ast
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


def _load_hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def doc_pages() -> list[Path]:
    return sorted(DOCS.rglob("*.md"))


def user_text_files() -> list[Path]:
    """The markdown a user reads: README, CHANGELOG, BENCHMARKS, experiments, docs."""
    files = [ROOT / "README.md", ROOT / "CHANGELOG.md", ROOT / "BENCHMARKS.md"]
    files += sorted((ROOT / "experiments").rglob("README.md"))
    files += doc_pages()
    return [f for f in files if f.exists()]


def public_names() -> dict[str, str]:
    """jaxrl_hb's public names and their modules (`_PUBLIC` in jaxrl_hb/__init__.py)."""
    tree = ast.parse((ROOT / "jaxrl_hb" / "__init__.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "_PUBLIC":
            return ast.literal_eval(node.value)
    raise AssertionError("jaxrl_hb/__init__.py has no _PUBLIC table")


# --- (a) the site builds --------------------------------------------------------------


def test_site_builds_strict(tmp_path):
    if importlib.util.find_spec("mkdocs") is None:
        pytest.skip("mkdocs is not installed (pip install -e '.[dev]')")
    site = tmp_path / "site"
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1", JAX_PLATFORMS="cpu")
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "-d", str(site)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    cli = (site / "reference" / "cli" / "index.html").read_text()
    for command in ("jaxrl_hb.run", "jaxrl_hb.evaluate", "jaxrl_hb.export", "jaxrl_hb.aggregate"):
        assert f"usage: python -m {command}" in cli, command
    assert "<!-- cli:" not in cli
    api = (site / "reference" / "api" / "index.html").read_text()
    for name, module in public_names().items():
        assert f'id="{module}.{name}"' in api, f"the API page lacks jaxrl_hb.{name}"
    # Every figure the pages show is in the site.
    for site_path in _load_hooks().figure_files():
        assert (site / site_path).is_file(), site_path


# --- (b) relative links resolve -------------------------------------------------------

_FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
_INLINE_CODE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_HTML_LINK = re.compile(r"""<(?:img|a)\b[^>]*?\b(?:src|href)=["']([^"']+)["']""")


def links(path: Path) -> list[str]:
    text = _INLINE_CODE.sub("", _FENCE.sub("", path.read_text()))
    return _LINK.findall(text) + _HTML_LINK.findall(text)


def github_slug(heading: str) -> str:
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors_of(path: Path) -> set[str]:
    text = _FENCE.sub("", path.read_text())
    return {github_slug(h) for h in re.findall(r"^#{1,6}\s+(.+?)\s*#*\s*$", text, re.M)}


def _external(target: str) -> bool:
    return bool(re.match(r"[a-z][a-z0-9+.-]*:", target, re.I)) or target.startswith("//")


def test_readme_links_resolve():
    readme = ROOT / "README.md"
    bad = []
    for target in links(readme):
        if _external(target):
            continue
        file_part, _, anchor = target.partition("#")
        dest = (readme.parent / file_part).resolve() if file_part else readme
        if ROOT not in dest.parents and dest != ROOT:
            bad.append(f"{target}: outside the repository")
        elif not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors_of(dest):
            bad.append(f"{target}: no heading #{anchor} in {dest.name}")
    assert not bad, "README.md:\n" + "\n".join(bad)


def test_docs_links_resolve():
    hooks = _load_hooks()
    bad = []
    for page in doc_pages():
        for target in links(page):
            where = f"{page.relative_to(ROOT)}: {target}"
            if _external(target):
                bad.append(f"{where}: the docs link nothing outside the repository")
                continue
            file_part = target.partition("#")[0]
            if not file_part:
                continue  # an anchor of the page itself: the strict build checks it
            dest = (page.parent / file_part).resolve()
            if DOCS not in dest.parents:
                bad.append(f"{where}: outside docs/ (mkdocs serves only docs/ and figures/)")
                continue
            site_path = dest.relative_to(DOCS).as_posix()
            if site_path.startswith(hooks.FIGURES + "/"):
                source = hooks.figure_source(site_path)
                if source is None or not (ROOT / source).is_file():
                    bad.append(f"{where}: no such figure in the repository")
            elif not dest.is_file():
                bad.append(f"{where}: no such page")
    assert not bad, "\n".join(bad)


def test_every_figure_shown_names_its_commit():
    """A figure on a page has a caption naming the command or config and the commit."""
    figure = re.compile(r"<figure\b.*?</figure>", re.S)
    bad = []
    for page in doc_pages():
        for block in figure.findall(page.read_text()):
            caption = re.search(r"<figcaption>(.*?)</figcaption>", block, re.S)
            text = caption.group(1) if caption else ""
            has_commit = re.search(r"\bcommits? [0-9a-f]{7,40}\b", text)
            has_source = re.search(r"<code>[^<]*(python|config\.json)[^<]*</code>", text)
            if not (has_commit and has_source):
                bad.append(f"{page.relative_to(ROOT)}: {block[:120]!r}")
    assert not bad, "figures without a command/config and commit:\n" + "\n".join(bad)


# --- (c) no words of the development process ------------------------------------------

FORBIDDEN = [
    (re.compile(r"\bsess" + r"ions?\b", re.I), "a working " + "sess" + "ion"),
    (re.compile(r"\bissues?\s*#\s*\d+|\bissue\s+\d+\b", re.I), "a ticket number"),
    (re.compile(r"(?<![\w/.-])#\d{1,5}\b"), "a ticket number"),
    (re.compile(r"\btickets?\b", re.I), "a ticket"),
    (re.compile(r"\bhelper\b(?!\s+functions?\b)", re.I), "a helper"),
    (
        re.compile(r"\b(?:the|a|an|our|another|other|each|two|three|several)\s+helpers\b", re.I),
        "helpers",
    ),
    (re.compile(r"\bworking period\b", re.I), "a working period"),
    (re.compile(r"\.\./shared\b"), "a path outside the repository"),
    (re.compile(r"\b(?:PAPER|FACTS)\.md\b"), "a file outside the repository"),
    (re.compile(r"\.venv312\b"), "a development venv"),
    (
        re.compile(
            r"\b(?:at|started|starting|began|from|until|since|by|left\s+running)\s+"
            r"(?:about\s+|around\s+|~)?\d{1,2}:\d{2}(?::\d{2})?\b",
            re.I,
        ),
        "a clock time",
    ),
    (re.compile(r"\b\d{1,2}:\d{2}\s*(?:UTC|GMT|CES?T|[ap]\.?m\.?)(?![\w])", re.I), "a clock time"),
    (re.compile(r"\b\d{1,2}:\d{2}\s+(?:start(?:ed)?|left running)\b", re.I), "a clock time"),
]


def forbidden_in(text: str) -> list[str]:
    found = []
    for pattern, what in FORBIDDEN:
        for match in pattern.finditer(text):
            line = text.count("\n", 0, match.start()) + 1
            found.append(f"line {line}: {match.group(0)!r} ({what})")
    return found


def package_docstrings() -> list[tuple[str, str]]:
    """(where, docstring) of every module, class and function of the package."""
    out = []
    sources = sorted((ROOT / "jaxrl_hb").rglob("*.py")) + [DOCS / "hooks.py"]
    for path in sources:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            kinds = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
            if isinstance(node, kinds):
                doc = ast.get_docstring(node, clean=False)
                if doc:
                    name = getattr(node, "name", "<module>")
                    out.append((f"{path.relative_to(ROOT)}:{name}", doc))
    return out


def test_forbidden_patterns_catch_what_they_should():
    # The forbidden phrases are put together here, so this file holds none of them whole.
    issue, shared, paper = "iss" + "ue", "../" + "shared", "PAPER" + ".md"
    for text in (
        "as the " + "sess" + "ion found",
        f"see {issue} #12",
        f"fixed in {issue} 12",
        "(#34)",
        "the ticket",
        "a helper wrote it",
        "this working period",
        f"{shared}/notes",
        paper,
        ".venv312/bin/python",
        "started 14:05",
        "left running at 9:30",
        "at 14:05 the run",
    ):
        assert forbidden_in(text), text
    for text in (
        "the small pytree helpers the agents share",
        "jax-ml/jax#12868",
        "--designs 4:4,8:8,16:16",
        "11m25s of wall time",
        "# a heading",
        "at 1,200 env steps",
    ):
        assert not forbidden_in(text), text


def test_no_development_words_in_user_text():
    bad = []
    for path in user_text_files():
        bad += [f"{path.relative_to(ROOT)} {hit}" for hit in forbidden_in(path.read_text())]
    for where, doc in package_docstrings():
        bad += [f"{where} (docstring) {hit}" for hit in forbidden_in(doc)]
    assert not bad, "\n".join(bad)
