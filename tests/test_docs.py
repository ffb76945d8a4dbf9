"""The documents a clone carries: the README for users, references that resolve inside the repository."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

from conftest import ROOT

README = ROOT / "README.md"
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".in", ""}


def repository_files() -> list[Path]:
    """Tracked and new files outside tests/ (git's list where there is one, else a walk)."""
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                            capture_output=True, text=True)
    if listed.returncode == 0:
        paths = [ROOT / n for n in listed.stdout.split("\0") if n]
    else:
        paths = [p for p in ROOT.rglob("*") if ".git" not in p.parts and not any(
            part.startswith(".venv") or part in ("out", "dist", "wheels", "build") for part in p.parts)]
    return [p for p in paths if p.is_file() and p.relative_to(ROOT).parts[0] != "tests"
            and not p.relative_to(ROOT).parts[0].startswith(".venv")
            and (p.suffix in TEXT_SUFFIXES or p.name == "Makefile")]


def test_nothing_outside_the_tests_refers_to_the_shared_design_documents():
    bad = []
    for path in repository_files():
        text = path.read_text(encoding="utf-8", errors="replace")
        for pattern in (r"shared/docs", r"DESIGN §", r"DESIGN\.md"):
            if re.search(pattern, text):
                bad.append(f"{path.relative_to(ROOT)}: {pattern}")
    assert not bad, bad


def test_design_references_name_existing_sections():
    anchors = set(re.findall(r'<a id="([a-z0-9-]+)"></a>', (ROOT / "docs" / "design.md").read_text()))
    assert {"architecture", "data-model", "data-driven-method", "evaluation-protocol"} <= anchors
    missing = []
    for path in repository_files():
        for anchor in re.findall(r"design\.md#([a-z0-9-]+)", path.read_text(encoding="utf-8", errors="replace")):
            if anchor not in anchors:
                missing.append(f"{path.relative_to(ROOT)}: #{anchor}")
    assert not missing, missing


def test_readme_is_short_and_names_no_issue_commit_or_log():
    text = README.read_text()
    assert len(text.splitlines()) <= 300
    assert not re.search(r"\bissues? ?#?\d+|(?<![\w&])#\d+\b", text, re.I), "an issue reference"
    assert not re.search(r"\b[0-9a-f]{7,40}\b", text), "a commit hash"


def test_readme_links_resolve():
    text = README.read_text()
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if target.startswith(("http://", "https://")):
            continue
        assert (ROOT / target.split("#")[0]).exists(), target


def test_readme_keeps_the_two_commands_of_a_fresh_machine():
    text = README.read_text()
    assert re.search(r"^make demo\b", text, re.M) and re.search(r"^make test\b", text, re.M)
    assert "make test" in (ROOT / ".ci" / "run").read_text()
