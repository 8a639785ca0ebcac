"""The help every command shows: what it does, its options, and examples, all from the
command's own module docstring (its first line; its indented lines are the examples)."""
from __future__ import annotations

import argparse


def parser(prog: str, doc: str, **kwargs) -> argparse.ArgumentParser:
    """An ArgumentParser for ``prog`` whose ``--help`` shows ``doc``: the first
    paragraph and the prose as the description, the indented lines as examples."""
    blocks = [b for b in doc.strip().split("\n\n") if b.strip()]
    prose = [" ".join(b.split()).replace("``", "") for b in blocks if not b.startswith("    ")]
    examples = [ln.strip() for b in blocks if b.startswith("    ") for ln in b.splitlines() if ln.strip()]
    epilog = "examples:\n" + "\n".join(f"  {ln}" for ln in examples) if examples else None
    return argparse.ArgumentParser(prog=prog, description="\n\n".join(_wrap(p) for p in prose), epilog=epilog,
                                   formatter_class=argparse.RawDescriptionHelpFormatter, **kwargs)


def _wrap(text: str, width: int = 88) -> str:
    lines, line = [], ""
    for word in text.split():
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}" if line else word
    return "\n".join(lines + [line])
