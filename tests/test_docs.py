"""The docs match the code: README and conventions code blocks run, every ``attopt`` command
line in them parses, links resolve, docstrings name the integrator the code uses, and every
mention of "the notes" cites them."""
from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from attopt.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = [README, *sorted((ROOT / "docs").glob("*.md"))]
RUNNABLE = [README, ROOT / "docs" / "conventions.md"]   # whose Python blocks are complete programs


def _blocks(path, lang):
    return re.findall(rf"```{lang}\n(.*?)```", path.read_text(encoding="utf-8"), re.S)


def _python_blocks():
    return [(p.name, i, code) for p in RUNNABLE for i, code in enumerate(_blocks(p, "python"))]


@pytest.mark.parametrize("name,i,code", _python_blocks(), ids=lambda v: str(v)[:20])
def test_python_blocks_run(name, i, code, tmp_path, monkeypatch):
    """Each Python block runs as written (from a scratch folder holding the shipped problems,
    so nothing is written into the repository); its own asserts check the figures."""
    (tmp_path / "problems").symlink_to(ROOT / "problems")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{name}[{i}]", "exec"), {"__name__": f"doc_{i}"})


def _commands():
    out = []
    for p in DOCS:
        for block in _blocks(p, "bash"):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.split(" #")[0].strip()
                for part in line.split("&&"):
                    part = part.strip()
                    if part.startswith("attopt "):
                        out.append((p.name, shlex.split(part)[1:]))
    return out


COMMANDS = _commands()


def test_readme_shows_every_command():
    shown = {argv[0] for _, argv in COMMANDS}
    from attopt.cli import COMMAND_MODULES
    commands = {m.rsplit(".", 1)[1] for m in COMMAND_MODULES}
    assert commands <= shown, commands - shown


@pytest.mark.parametrize("doc,argv", COMMANDS, ids=lambda v: " ".join(v) if isinstance(v, list)
                         else v)
def test_command_lines_parse(doc, argv):
    args = build_parser().parse_args(argv)
    assert args.command == argv[0]
    path = getattr(args, "file", None)
    if path is not None and not path.isupper():     # FILE, DIR: placeholders
        assert (ROOT / path).exists(), path


def test_check_lines_succeed(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    checks = [argv for _, argv in COMMANDS if argv[0] == "check"]
    assert checks
    for argv in checks:
        assert main(argv) == 0, argv
    capsys.readouterr()


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_links_resolve(doc):
    for target in re.findall(r"\]\(([^)#]+)\)", doc.read_text(encoding="utf-8")):
        if target.startswith(("http://", "https://")):
            continue
        assert (doc.parent / target).exists(), f"{doc.name} links to missing {target}"


def _sources():
    return sorted(p for p in (ROOT / "attopt").rglob("*.py"))


def test_no_docstring_names_an_integrator_the_code_does_not_use():
    """The slew verification re-integrates with attopt.dynamics.integrators.simulate_zoh; no
    attopt docstring may claim scipy's DOP853 does it."""
    offenders = [str(p.relative_to(ROOT)) for p in _sources()
                 if "DOP853" in p.read_text(encoding="utf-8")]
    assert not offenders
    readme = README.read_text(encoding="utf-8")
    assert "CVODES (rtol" not in readme


def test_the_notes_are_cited():
    """Every module (and doc) that refers to "the notes" names their source."""
    pattern = re.compile(r"\bthe notes\b|\bnotes'|\(notes[:,]", re.I)
    missing = []
    for p in [*_sources(), *DOCS]:
        text = p.read_text(encoding="utf-8")
        if pattern.search(text) and "Bernelli Zazzera" not in text:
            missing.append(str(p.relative_to(ROOT)))
    assert not missing, f"cite the notes (docs/references.md) in: {missing}"


def test_conventions_live_in_the_repository():
    text = (ROOT / "docs" / "conventions.md").read_text(encoding="utf-8")
    for needle in ("scalar last", "A_BN", "hdot_w = tau_w", "SI everywhere", "--force"):
        assert needle in text
    for p in _sources():
        assert "shared CONVENTIONS.md" not in p.read_text(encoding="utf-8"), p
