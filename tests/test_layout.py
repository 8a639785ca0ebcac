"""The Layout block of the contributing docs is the tree: every path it names exists, and every module
of the package is named in it."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "difference_rewards"


def layout_block() -> list[str]:
    text = (ROOT / "docs" / "contributing.md").read_text()
    section = text.split("\n## Layout\n", 1)[1]
    return section.split("```", 2)[1].strip("\n").splitlines()


def entries():
    """(path, the .py names its description lists) per named path: top-level lines
    name paths from the root, indented lines paths inside the last top-level one."""
    top, out = None, []
    for line in layout_block():
        parts = re.split(r"\s{2,}", line.strip(), maxsplit=1)
        desc = parts[1] if len(parts) > 1 else ""
        for name in re.split(r"[,\s]+", parts[0]):
            if not line.startswith(" "):
                top = name
                out.append((ROOT / name, re.findall(r"\b\w+\.py\b", desc)))
            else:
                out.append((ROOT / top / name, re.findall(r"\b\w+\.py\b", desc)))
    return out


def test_every_path_in_the_layout_block_exists():
    for path, described in entries():
        rel = str(path.relative_to(ROOT))
        if "<" in rel:  # a pattern such as conf/<axis>/<option>.yaml: its fixed part exists
            assert (ROOT / rel.split("<")[0]).exists(), rel
            continue
        assert path.exists(), f"docs/contributing.md Layout names {rel}, which does not exist"
        for name in described:
            assert (path / name).exists(), f"docs/contributing.md Layout says {rel} holds {name}; it does not"


def test_every_module_of_the_package_is_in_the_layout_block():
    described = {}
    for path, names in entries():
        described.setdefault(path, set()).update(names)
    for item in sorted(PACKAGE.iterdir()):
        if item.name.startswith(("_", ".")) or item.suffix not in (".py", "") or item.name == "__pycache__":
            continue
        assert item in described, f"docs/contributing.md Layout does not list difference_rewards/{item.name}"
        if item.is_dir():
            modules = {p.name for p in item.glob("*.py") if p.name != "__init__.py"}
            missing = modules - described[item]
            assert not missing, f"docs/contributing.md Layout's difference_rewards/{item.name}/ line does not name {sorted(missing)}"
