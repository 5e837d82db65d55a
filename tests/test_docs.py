"""The documentation stands alone: every link and doc path it names exists, nothing a user
reads points into the developers' folder beside the repository, and every command and
subcommand of ``robotapp`` has a description in its ``--help``."""

from __future__ import annotations

import argparse
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

from robotapp.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]

#: The documents a user reads.
DOCS = sorted([ROOT / "README.md", ROOT / "models" / "README.md", *(ROOT / "docs").glob("*.md")])

#: Where strings a user sees (help texts, docstrings, error messages) and shipped files live.
SOURCE_DIRS = ("robotapp", "drivers", "behaviors", "config")

#: ``[text](target)``; the target ends at the first space or closing parenthesis.
MARKDOWN_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
#: A doc path named in the text, ``docs/x.md`` or ``models/README.md``, from the repository
#: root (not part of a longer path such as ``../models/README.md``, which is a link's).
DOC_PATH = re.compile(r"(?<![\w./-])((?:docs|models)/[\w.-]+(?:/[\w.-]+)*\.md)\b")
#: The developers' folder beside the repository: users never have it.
DEVELOPER_FOLDER = re.compile(r"\.\./shared\b|/shared/")


def relative_links(text: str) -> Iterator[str]:
    """The targets of the Markdown links in ``text`` that name a file of the repository
    (not a web address, a mail address or an anchor of the same page), anchor removed."""
    for match in MARKDOWN_LINK.finditer(text):
        target = match.group(1)
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        yield target.split("#", 1)[0]


def missing_links(doc: Path) -> list[str]:
    """The links and doc paths of ``doc`` that name no existing file, as ``target`` strings.
    A link is relative to the document's folder; a doc path to the repository root."""
    text = doc.read_text(encoding="utf-8")
    missing = [t for t in relative_links(text) if not (doc.parent / t).exists()]
    missing += [p for p in DOC_PATH.findall(text) if not (ROOT / p).exists()]
    return missing


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_link_and_doc_path_names_an_existing_file(doc: Path) -> None:
    assert missing_links(doc) == []


def test_a_broken_link_is_caught(tmp_path: Path) -> None:
    doc = tmp_path / "docs" / "page.md"
    doc.parent.mkdir()
    (tmp_path / "docs" / "there.md").write_text("# there\n")
    doc.write_text(
        "[fine](there.md#a-part) [web](https://example.org/x.md) [anchor](#top)\n"
        '[gone](missing.md) and [gone too](../nowhere/file.md "title")\n'
    )
    assert [t for t in relative_links(doc.read_text()) if not (doc.parent / t).exists()] == [
        "missing.md",
        "../nowhere/file.md",
    ]
    assert DOC_PATH.findall("see `docs/bench.md`, docs/x.md; not ../models/README.md") == [
        "docs/bench.md",
        "docs/x.md",
    ]


def test_the_repository_documents_exist_and_are_checked() -> None:
    names = {str(p.relative_to(ROOT)) for p in DOCS}
    for name in ("README.md", "models/README.md", "docs/scenario-format.md", "docs/robotino.md"):
        assert name in names


def test_doc_paths_in_the_code_name_existing_docs() -> None:
    """Help texts, docstrings and messages that name a doc name one that exists."""
    missing = [
        f"{path.relative_to(ROOT)}: {name}"
        for folder in SOURCE_DIRS[:3]
        for path in sorted((ROOT / folder).rglob("*.py"))
        for name in DOC_PATH.findall(path.read_text(encoding="utf-8"))
        if not (ROOT / name).exists()
    ]
    assert missing == []


def user_files() -> Iterator[Path]:
    yield from DOCS
    for folder in SOURCE_DIRS:
        for pattern in ("*.py", "*.toml"):
            yield from sorted((ROOT / folder).rglob(pattern))


def test_nothing_a_user_reads_points_to_the_developers_folder() -> None:
    found = [
        f"{path.relative_to(ROOT)}:{number}: {line.strip()}"
        for path in user_files()
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
        if DEVELOPER_FOLDER.search(line)
    ]
    assert found == []


def commands(
    parser: argparse.ArgumentParser, name: str = "robotapp"
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """``parser`` and every subcommand's parser below it, with the command line's words."""
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for word, sub in action.choices.items():
                yield from commands(sub, f"{name} {word}")


def test_every_command_and_subcommand_has_a_description() -> None:
    found = dict(commands(build_parser()))
    assert {"robotapp run", "robotapp check-config", "robotapp dataset synth"} <= set(found)
    assert [name for name, p in found.items() if not (p.description or "").strip()] == []


def test_run_check_config_and_doctor_take_the_configuration_the_same_ways() -> None:
    parser = build_parser()
    for command in ("run", "check-config", "doctor"):
        long_form = parser.parse_args([command, "--config", "a.toml"])
        positional = parser.parse_args([command, "a.toml", "--set", "motion.rate_hz=5"])
        assert (long_form.config, long_form.config_file) == ("a.toml", None)
        assert (positional.config, positional.config_file) == (None, "a.toml")
        assert positional.overrides == ["motion.rate_hz=5"]
