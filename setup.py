"""Build hook: ship the top-level ``conf/``, ``sweeps/`` and analysis notebooks inside
the package, so an installed wheel composes the same configs with no checkout.

Everything else about the package is in pyproject.toml. The folders and patterns that
ship are ``difference_rewards.config.resources.SHIPPED_FOLDERS`` (read from that file,
not imported, so building needs no dependency installed). Editable installs copy
nothing: they read the checkout's folders, which users edit.
"""
import importlib.util
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


def shipped_folders() -> dict:
    spec = importlib.util.spec_from_file_location("_resources", ROOT / "difference_rewards" / "config" / "resources.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.SHIPPED_FOLDERS


class BuildWithShipped(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        target = Path(self.build_lib) / "difference_rewards" / "_shipped"
        shutil.rmtree(target, ignore_errors=True)
        for folder, pattern in shipped_folders().items():
            for src in sorted((ROOT / folder).glob(pattern)):
                dest = target / folder / src.relative_to(ROOT / folder)
                dest.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dest)


setup(cmdclass={"build_py": BuildWithShipped})
