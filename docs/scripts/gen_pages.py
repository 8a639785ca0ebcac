"""Build-time pages (mkdocs-gen-files): the results and the robot stack's README, which
live beside their code, are copied into the site as they are, with their figures."""
from pathlib import Path

import mkdocs_gen_files

ROOT = Path(__file__).resolve().parents[2]

for source, page in (("analysis/RESULTS.md", "results.md"), ("deploy/README.md", "robots.md")):
    with mkdocs_gen_files.open(page, "w") as f:
        f.write((ROOT / source).read_text())
    mkdocs_gen_files.set_edit_path(page, source)

for figure in sorted((ROOT / "analysis/figures").glob("*.png")):
    with mkdocs_gen_files.open(f"figures/{figure.name}", "wb") as f:
        f.write(figure.read_bytes())
