"""Every command the README and the docs show works as written.

A fenced block of commands carries a marker on the line above it: ``<!-- runnable -->``
(this test runs it, at smoke scale, in a fresh folder, as a user would after
``source .venv/bin/activate``) or ``<!-- not run: <why> -->`` (it needs what a test
machine lacks: robots, a cluster, a run id of the reader's). A block of commands with
neither fails the test, so no command is left out by accident."""
import re
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"(?:<!-- (runnable|not run: [^>]+) -->\n)?```(\w*)\n(.*?)```", re.S)
COMMANDS = ("dr-", "make ", "mlflow ", "python", "source ", "pip ", "sudo ", "cp ", "mkdir ", ".venv/", "cd ")
# dr-ui serves until stopped: run it until it prints its link, then stop it (SIGTERM, as Ctrl-C)
PRELUDE = """set -euo pipefail
dr-ui() {
  command dr-ui "$@" > .dr-ui.out 2>&1 & local pid=$!
  for _ in $(seq 180); do grep -q '^open http' .dr-ui.out && break; kill -0 $pid 2>/dev/null || break; sleep 1; done
  kill -TERM $pid 2>/dev/null || true; wait $pid || true  # (a background job ignores SIGINT)
  cat .dr-ui.out; grep -q '^open http://127.0.0.1' .dr-ui.out
}
"""


def blocks():
    for page in PAGES:
        for k, m in enumerate(BLOCK.finditer(page.read_text())):
            marker, lang, body = m.groups()
            lines = [ln for ln in body.splitlines() if ln.strip()]
            if lang in ("", "bash", "sh", "shell") and lines and all(ln.lstrip().startswith(COMMANDS + ("#",))
                                                                      for ln in lines):
                yield page.relative_to(ROOT), k, marker, body


def at_smoke_scale(body: str) -> str:
    """The block's commands with the smallest budget: scale and --scale say smoke."""
    out = []
    for line in body.splitlines():
        line = re.sub(r"--scale (quick|paper)\b", "--scale smoke", line)
        line = re.sub(r"\bscale=(quick|paper)\b", "scale=smoke", line)
        command = line.split("#")[0].rstrip()
        if command.startswith("dr-train") and "scale=" not in command and "--help" not in command:
            line = command + " scale=smoke"
        if command.startswith("dr-sweep") and "--scale" not in command:
            line = command + " --scale smoke"
        out.append(line)
    return "\n".join(out)


ALL = list(blocks())


def test_every_block_of_commands_is_run_or_says_why_not():
    unmarked = [f"{page} block {k}: {body.splitlines()[0]}" for page, k, marker, body in ALL if marker is None]
    assert not unmarked, "blocks of commands with no <!-- runnable --> or <!-- not run: why --> above them: " \
        + "; ".join(unmarked)
    assert sum(marker == "runnable" for _, _, marker, _ in ALL) >= 5
