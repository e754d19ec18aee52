"""The layers import one way: cli -> library -> binding -> C. A library module
never imports the command line (nor argparse, which belongs to cli/)."""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "python" / "strapdown"


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            # resolve relative imports against the package path
            if node.level:
                base = path.relative_to(PKG.parent).with_suffix("").parts[:-node.level]
                mod = ".".join(base + ((mod,) if mod else ()))
            yield mod
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name


def test_library_never_imports_the_cli_nor_argparse():
    bad = []
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(PKG)
        if rel.parts[0] == "cli":
            continue
        for mod in _imports(path):
            if mod.startswith("strapdown.cli") or mod == "argparse":
                bad.append(f"{rel}: {mod}")
    assert not bad, bad
