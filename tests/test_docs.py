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


# `from hiril.x import y`, `import hiril.x`, `python -m hiril.x` in the files CI and the image run
# but no Python test imports: a module renamed in the package must be renamed there too.
_MOD = r"hiril(?:\.[a-z_][a-z0-9_]*)*\b(?!\.)"  # lower case: `hiril.ROLE` in a comment is a placeholder
_SCRIPT_REF = re.compile(rf"(?:from\s+({_MOD})\s+import\s+(\w+)|import\s+({_MOD})|-m\s+({_MOD}))")


def _scripts() -> list[Path]:
    files = [*ROOT.glob("services/**/*.sh"), *ROOT.glob("services/**/*.py"), *ROOT.glob(".ci/*"),
             *ROOT.glob("compose*.yaml"), *ROOT.glob("services/compose*.yaml"), *ROOT.glob("services/Dockerfile*"),
             *ROOT.glob("bench/*.sh")]
    return sorted({p for p in files if p.is_file()})


def test_every_hiril_module_named_by_a_script_or_compose_file_imports() -> None:
    import importlib

    refs: set[tuple[str, str | None, str]] = set()
    for f in _scripts():
        for m in _SCRIPT_REF.finditer(f.read_text(errors="replace")):
            mod = m.group(1) or m.group(3) or m.group(4)
            refs.add((mod, m.group(2), str(f.relative_to(ROOT))))
    assert any(f == "services/compose-smoke.sh" for _, _, f in refs), "the scan found no reference in compose-smoke.sh"
    bad = []
    for mod, name, where in sorted(refs, key=str):
        try:
            obj = importlib.import_module(mod)
        except ModuleNotFoundError as e:
            bad.append(f"{where}: {mod} ({e})")
            continue
        if name is not None and not hasattr(obj, name) and importlib.util.find_spec(f"{mod}.{name}") is None:
            bad.append(f"{where}: {mod} has no {name}")
    assert not bad, "stale module references:\n" + "\n".join(bad)


def test_every_role_of_the_image_entrypoint_is_a_module() -> None:
    import importlib.util

    text = (ROOT / "services" / "entrypoint.sh").read_text()
    roles = re.search(r"^# ROLE: (.+?),\n", text, re.M).group(1).split(" | ")
    assert "learner" in roles and "gate" in roles
    missing = [r for r in roles if importlib.util.find_spec(f"hiril.{r}") is None]
    assert not missing, f"services/entrypoint.sh names roles with no hiril.<role> module: {missing}"
