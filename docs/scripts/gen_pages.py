"""Build-time pages (mkdocs-gen-files): the configuration reference, generated from the
option registry, the schemas and their checks; the results and the robot stack's
README, which live beside their code, copied into the site as they are, with their
figures."""
from pathlib import Path

import mkdocs_gen_files

from difference_rewards.config.reference import reference_markdown

ROOT = Path(__file__).resolve().parents[2]

for source, page in (("analysis/RESULTS.md", "results.md"), ("deploy/README.md", "robots.md")):
    with mkdocs_gen_files.open(page, "w") as f:
        f.write((ROOT / source).read_text())
    mkdocs_gen_files.set_edit_path(page, source)

for figure in sorted((ROOT / "analysis/figures").glob("*.png")):
    with mkdocs_gen_files.open(f"figures/{figure.name}", "wb") as f:
        f.write(figure.read_bytes())

with mkdocs_gen_files.open("reference.md", "w") as f:
    f.write(reference_markdown())
mkdocs_gen_files.set_edit_path("reference.md", "difference_rewards/config/reference.py")
