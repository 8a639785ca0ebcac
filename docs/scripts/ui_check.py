"""Check what a user sees in the MLflow UI, in headless Chromium against the real `mlflow ui`.

    python docs/scripts/ui_check.py            # a smoke sweep in a new folder, then screenshots
    python docs/scripts/ui_check.py --out ui-screenshots

It runs `dr-sweep figure2 --scale smoke` in a fresh folder, starts `dr-ui` there (the
real `mlflow ui`), and has Chromium (Debian's `chromium`, headless) render the pages a
user opens: the link dr-ui prints (the experiment's runs), the sweep's parent run, its
learning-curve artifact and the chart view. Each page is saved as a PNG and its
rendered text is checked: the runs are listed, the page is not MLflow's GenAI start
page, and the chart view has no empty section. Exit 0 when every check holds.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

BIN = Path(sys.executable).parent
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--window-size=1600,1000", "--virtual-time-budget=20000"]


def chromium(url: str, profile: Path, *what: str) -> str:
    out = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *what, url],
                         capture_output=True, text=True, timeout=180)
    return out.stdout


def text_of(dom: str) -> str:
    dom = re.sub(r"<(script|style)[^>]*>.*?</\1>", " ", dom, flags=re.S)
    return " ".join(re.sub(r"<[^>]+>", " ", dom).split())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("ui-screenshots"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "CI": "true"}
    env.pop("MLFLOW_TRACKING_URI", None)
    work = Path(tempfile.mkdtemp(prefix="dr-ui-check-"))
    subprocess.run([BIN / "dr-sweep", "figure2", "--scale", "smoke"], cwd=work, env=env, check=True,
                   stdout=subprocess.DEVNULL)
    info = json.loads((work / "multirun/figure2-smoke/mlflow_sweep.json").read_text())
    ui = subprocess.Popen([BIN / "dr-ui", "--experiment", "figure2-smoke", "--port", "5055"], cwd=work, env=env,
                          stdout=subprocess.PIPE, text=True)
    failures = []
    try:
        link = next(line.split()[1] for line in ui.stdout if line.startswith("open "))
        base = link.split("/#/")[0]
        exp, parent = info["experiment_id"], info["parent_run_id"]
        table = link.replace("&compareRunsMode=CHART", "")
        pages = {
            "1-charts": link,  # what dr-ui prints: the chart view
            "2-runs-table": table,
            "3-sweep-run": f"{base}/#/experiments/{exp}/runs/{parent}?workflowType=machine_learning",
            "4-sweep-figure": f"{base}/#/experiments/{exp}/runs/{parent}/artifacts/learning_curves.png"
                              "?workflowType=machine_learning",
        }
        profile = work / "chromium-profile"
        for name, url in pages.items():
            shot = args.out / f"{name}.png"
            chromium(url, profile, f"--screenshot={shot.resolve()}")
            text = text_of(chromium(url, profile, "--dump-dom"))
            (args.out / f"{name}.txt").write_text(text)
            print(f"{shot}: {shot.stat().st_size if shot.exists() else 0:,} bytes  <- {url}")
            if "Send your first trace" in text:
                failures.append(f"{name}: opened on MLflow's GenAI page")
            if name in ("1-charts", "2-runs-table") and "bar-difference-seed0" not in text:
                failures.append(f"{name}: the job runs are not listed")
            if name == "1-charts":
                if "No charts in this section" in text:
                    failures.append(f"{name}: an empty chart section")
                after = text.split("Mean over each job's trials", 1)[-1].split()
                if "Mean over each job's trials" not in text or not after[1:3] or "G" not in after[:4]:
                    failures.append(f"{name}: the mean G is not the first chart")
            if name == "2-runs-table" and "G_greedy" not in text:
                failures.append(f"{name}: no metric columns")
            if name == "3-sweep-run" and "sweep figure2-smoke" not in text:
                failures.append(f"{name}: not the sweep's run page")
            if name == "4-sweep-figure" and "learning_curves.png" not in text:
                failures.append(f"{name}: the sweep's figure is not there")
    finally:
        ui.send_signal(signal.SIGINT)
        ui.wait(timeout=30)
        shutil.rmtree(work, ignore_errors=True)
    for f in failures:
        print(f"FAILED: {f}")
    print("ui check:", "ok" if not failures else f"{len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
