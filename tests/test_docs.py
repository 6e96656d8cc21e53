"""The method reference ships in the repository, and every citation of it resolves."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
METHOD = (ROOT / "docs" / "method.md").read_text(encoding="utf-8")
SOURCES = [p for p in (ROOT / "src").rglob("*") if p.suffix in (".py", ".toml")]
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", ROOT / "benchmarks" / "README.md",
         *sorted((ROOT / "docs").glob("*.md"))]


def _cited(pattern):
    for p in SOURCES + PAGES:
        for m in re.finditer(pattern, p.read_text(encoding="utf-8")):
            yield p.name, m.group(1)


def test_nothing_points_outside_the_repository():
    for p in SOURCES + PAGES:
        assert "../shared" not in p.read_text(encoding="utf-8"), p


def test_every_cited_section_exists():
    sections = set(re.findall(r"^## (\d+)\.", METHOD, re.M))
    cited = list(_cited(r"docs/method\.md,? sections? (\d+)"))
    assert len(cited) > 20   # the docstrings do cite it
    for where, n in cited:
        assert n in sections, f"{where} cites section {n}"


def test_every_equation_label_is_used_once():
    labels = re.findall(r"^ {4,}\S.*\((\d+)\)\s*$", METHOD, re.M)   # equation lines only
    assert len(labels) == len(set(labels)), sorted(x for x in labels if labels.count(x) > 1)


def test_every_cited_equation_and_requirement_exists():
    eqs = set(re.findall(r"\((\d+)\)\s*$", METHOD, re.M))
    for where, n in _cited(r"docs/method\.md,? Eq\. \(?(\d+)"):
        assert n in eqs, f"{where} cites Eq. {n}"
    for where, r in _cited(r"docs/method\.md,? (R\d)"):
        assert f"**{r}," in METHOD, f"{where} cites {r}"
    for where, n in _cited(r"pitfall (\d)"):
        assert re.search(rf"^{n}\. ", METHOD, re.M), f"{where} cites pitfall {n}"


def test_every_relative_link_resolves():
    """The README and the docs link each other; a page moved or renamed breaks a link."""
    for page in PAGES:
        for target in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", page.read_text(encoding="utf-8")):
            assert (page.parent / target).exists(), f"{page.name} links {target}"


def test_the_readme_fits_on_a_screen_and_the_index_names_every_page():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 200
    index = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    for page in (ROOT / "docs").glob("*.md"):
        assert page.name == "index.md" or f"({page.name}" in index, page.name


def test_every_measured_block_has_the_script_that_writes_it():
    """A block between ``<!-- NAME:begin -->`` markers is written by a benchmark script
    (benchmarks/doc_markers.py), never typed by hand: each has its script, each script's
    block its markers."""
    blocks = {(p, m) for p in PAGES
              for m in re.findall(r"<!-- (\w+):begin -->", p.read_text(encoding="utf-8"))}
    writers = {m for s in (ROOT / "benchmarks").glob("*.py")
               for m in re.findall(r'write_between\([^,]+, "(\w+)"', s.read_text(encoding="utf-8"))}
    assert {m for _, m in blocks} == writers, (blocks, writers)
    for page, name in blocks:
        assert page.read_text(encoding="utf-8").count(f"<!-- {name}:end -->") == 1, page


def test_the_index_lists_the_public_api():
    """docs/index.md's Public API table names every name of ``dobsyn.__all__`` and no other
    (issue 38 item 5: a newcomer finds the public API on one page)."""
    import dobsyn
    text = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    table = text.split("## Public API", 1)[1].split("\n\n")[2]
    listed = set(re.findall(r"`(\w+)`", table))
    assert listed == set(dobsyn.__all__) - {"__version__"}
