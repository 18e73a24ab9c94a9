"""The model document belongs to the project (issue 9): docs/model.md exists, keeps the
section numbers the code cites, and every citation of it in the package, the README, the
notebooks, the tests and the benchmarks resolves to one of its section headings; nothing
cites the old design.md any more."""

import json
import re
import unicodedata
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "docs" / "model.md"

NUM = r"\d+(?:\.\d+)*(?!\.\d)"
# "§1.5", "§1.2–1.3" (a range), "§1–4"; a list is a § per item ("§1.6 and §4"). A § right
# after "Z23 " or "J14 " is a section of a paper, not of the model document.
SECTION_REF = re.compile(rf"(?<!Z23 )(?<!J14 )§\s?(?P<a>{NUM})(?:[–-](?P<b>{NUM}))?")
HEADING = re.compile(r"^(#{1,6})\s+(?P<num>\d+(?:\.\d+)*)\.?\s+(?P<title>\S.*)$", re.M)
OLD = re.compile(r"(?<![\w/.])design(?:\.md|(?= (?:sections? |eqs?\. )?\d))")


def sources():
    """(name, text) of every file that may cite the model document."""
    pats = ["hrcmap/**/*.py", "hrcmap/**/*.j2", "hrcmap/examples/*.toml", "tests/**/*.py",
            "benchmarks/**/*.py", "README.md", "docs/*.md"]
    here = Path(__file__).resolve()
    for pat in pats:
        for p in sorted(ROOT.glob(pat)):
            if p.resolve() != here:
                yield p.relative_to(ROOT).as_posix(), p.read_text(encoding="utf-8")
    for p in sorted((ROOT / "notebooks").glob("*.ipynb")):
        nb = json.loads(p.read_text(encoding="utf-8"))
        text = "\n".join("".join(c.get("source", "")) for c in nb["cells"])
        yield p.relative_to(ROOT).as_posix(), text


def headings():
    return {m.group("num"): m.group("title")
            for m in HEADING.finditer(MODEL.read_text(encoding="utf-8"))}


def test_model_document_keeps_the_cited_section_numbers():
    assert MODEL.is_file()
    h = headings()
    # The numbering the code has always cited (design.md's), one to one.
    for n in ["1", "1.1", "1.2", "1.3", "1.4", "1.5", "1.6", "2", "3", "4"]:
        assert n in h, n
    assert "Switching" in h["1.5"] and "coupled" in h["1"].lower()
    text = MODEL.read_text(encoding="utf-8")
    # The sign convention everything rests on, and eq. 26 written in it.
    assert "F = -K_HR (x_R + x_H)" in text
    assert "K_Rp K_Hp + (K_Rp K_Hf + K_Hp K_Rf) K_HR > 0" in text


def _slug(title):
    """GitHub's heading anchor: lower case, punctuation dropped, spaces to hyphens."""
    s = "".join(c for c in title.lower()
                if c in " -_" or unicodedata.category(c)[0] in "LN")
    return s.replace(" ", "-")


def test_model_document_links_resolve():
    text = MODEL.read_text(encoding="utf-8")
    anchors = {_slug(m.group(2)) for m in re.finditer(r"^(#{1,6})\s+(.+)$", text, re.M)}
    links = re.findall(r"\]\(#([^)]+)\)", text)
    assert links
    for a in links:
        assert a in anchors, a


def test_every_citation_resolves_to_a_section():
    h = headings()
    n_refs, bad = 0, []
    for name, text in sources():
        for m in SECTION_REF.finditer(text):
            n_refs += 1
            for end in (m.group("a"), m.group("b")):
                if end is not None and end not in h:
                    line = text.count("\n", 0, m.start()) + 1
                    bad.append(f"{name}:{line}: {m.group(0)}")
    assert not bad, "citations of missing sections:\n" + "\n".join(bad)
    assert n_refs > 100  # the search found the citations at all


def test_nothing_cites_design_md():
    left = []
    for name, text in sources():
        for m in OLD.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            left.append(f"{name}:{line}: {text.splitlines()[line - 1].strip()}")
    assert not left, "citations of design.md left:\n" + "\n".join(left)
