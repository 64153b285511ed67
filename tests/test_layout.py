"""The package layout shows the architecture (docs/design.md): imports point one way,
benchmark -> policy -> tokenizer, and LeRobot's configuration never pulls in the modeling."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "lerobot_baat"

# subpackage -> the subpackages of lerobot_baat it must not import (directly, anywhere in its modules)
FORBIDDEN = {
    "tokenizer": ("policy", "benchmark", "baselines"),
    "policy": ("benchmark", "baselines"),
    "baselines": ("policy", "benchmark", "tokenizer"),
}


def imported_modules(path: Path) -> set[str]:
    """Every `lerobot_baat...` module a file imports (absolute imports; the package uses no relative ones)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f"{path}: relative import of {node.module}"
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return {n for n in names if n == "lerobot_baat" or n.startswith("lerobot_baat.")}


def violations(sub: str, forbidden: tuple[str, ...]) -> list[str]:
    bad = []
    for path in sorted((PACKAGE / sub).rglob("*.py")):
        for mod in sorted(imported_modules(path)):
            parts = mod.split(".")
            if len(parts) == 1 or parts[1] in forbidden:
                bad.append(f"{path.relative_to(PACKAGE.parent)} imports {mod}")
    return bad


@pytest.mark.parametrize("sub", sorted(FORBIDDEN))
def test_imports_point_one_way(sub):
    assert (PACKAGE / sub / "__init__.py").is_file()
    assert violations(sub, FORBIDDEN[sub]) == []


def test_the_import_checker_sees_a_wrong_way_import(tmp_path, monkeypatch):
    # The checker itself: a tokenizer module importing the policy is reported.
    fake = tmp_path / "lerobot_baat"
    (fake / "tokenizer").mkdir(parents=True)
    (fake / "tokenizer" / "x.py").write_text("from lerobot_baat.policy.token_cache import LABELS_KEY\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", fake)
    assert violations("tokenizer", FORBIDDEN["tokenizer"]) == [
        "lerobot_baat/tokenizer/x.py imports lerobot_baat.policy.token_cache",
        "lerobot_baat/tokenizer/x.py imports lerobot_baat.policy.token_cache.LABELS_KEY",
    ]


def test_policy_modeling_does_not_import_its_processor():
    mods = imported_modules(PACKAGE / "policy" / "modeling_baat.py")
    assert not any(m.startswith("lerobot_baat.policy.processor_baat") for m in mods)


def test_configuration_does_not_load_the_modeling():
    # In a fresh process: importing the configuration (as LeRobot's config parsing does) must not import
    # the modeling module (torchvision, the AR transformer) nor the processor's modeling.
    code = (
        "import sys, lerobot_baat.policy.configuration_baat, lerobot_baat.baselines.mlp_bc.configuration_mlp_bc; "
        "print(sorted(m for m in sys.modules if m.startswith('lerobot_baat') and 'modeling_' in m))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_public_names_importable_from_the_package():
    import lerobot_baat
    from lerobot_baat.tokenizer import BAATTokenizer  # the pre-layout module path of the class still works

    for name in lerobot_baat.__all__:
        assert getattr(lerobot_baat, name) is not None
    assert lerobot_baat.BAATTokenizer is BAATTokenizer
    assert lerobot_baat.BAATPolicy.__module__ == "lerobot_baat.policy.modeling_baat"
