"""The docs hold together: every relative link in a Markdown file of the repository points at a file
that exists (results pages move to docs/results/archive/ as they are superseded)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _markdown() -> list[Path]:
    skip = {".venv", ".git", "runs", "node_modules"}
    return [p for p in ROOT.rglob("*.md") if not skip & set(p.relative_to(ROOT).parts)]


def test_every_relative_link_in_the_docs_resolves() -> None:
    broken = []
    for md in _markdown():
        for target in LINK.findall(md.read_text(errors="replace")):
            if re.match(r"^[a-z]+:", target) or target.startswith("#"):
                continue  # http:, mailto:, in-page anchors
            path = target.split("#", 1)[0]
            if path and not (md.parent / path).exists():
                broken.append(f"{md.relative_to(ROOT)} -> {target}")
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_the_architecture_diagram_draws_every_key_of_the_protocol(tmp_path: Path) -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("architecture", ROOT / "docs" / "architecture.py")
    arch = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(arch)
    drawn = {key for _, _, key, _ in arch.FLOWS}
    keys = arch.key_methods()
    assert keys - arch.WILDCARDS <= drawn, f"keys of hiril.transport.keys.Keys not in the diagram: {keys - drawn}"
    assert drawn <= keys, f"the diagram draws keys the protocol does not have: {drawn - keys}"
    assert arch.draw(tmp_path / "a.png").stat().st_size > 10_000
