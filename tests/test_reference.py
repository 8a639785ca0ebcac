"""The configuration reference and dr-train --help are generated from the registry, the
schemas and their checks: every option and field appears, no schema is a choice."""
import html
import os
import re
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import pytest

from conftest import dr_train
from difference_rewards.config import Config
from difference_rewards.config.reference import file_choices, rules
from difference_rewards.options import AXES, ConfigError, options

ROOT = Path(__file__).resolve().parents[1]


def every_name():
    """(what, text that must appear) for each option, field and top-level key."""
    for axis in AXES:
        for name, opt in options(axis).items():
            yield f"{axis}={name}", f"{axis}={name}"
            for f in fields(opt.schema):
                if f.name != "name":
                    yield f"{axis}.{f.name}", f"{axis}.{f.name}"
    for f in fields(Config.__dataclass_fields__["measure"].default_factory):
        yield f"measure.{f.name}", f"measure.{f.name}"
    for f in fields(Config):
        yield f.name, f"`{f.name}`" if f.name not in AXES else f"## {f.name}"
    for group in ("scale", "experiment"):
        for name in file_choices(group):
            yield f"{group}={name}", f"{group}={name}"


@pytest.fixture(scope="module")
def built_page(tmp_path_factory):
    site = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "DISABLE_MKDOCS_2_WARNING": "true"}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "-d", str(site)],
                          cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = html.unescape(re.sub(r"<[^>]+>", "", (site / "reference" / "index.html").read_text()))
    return text


def test_every_registered_option_field_and_key_is_on_the_built_reference_page(built_page):
    page = built_page.replace("¶", "")
    missing = [what for what, needle in every_name() if needle.strip("`# ") not in page]
    assert not missing, f"missing from the configuration reference: {missing}"


def outside(rule: str, value):
    """A value that breaks ``rule`` (as the reference prints it), or None for rules in words."""
    if rule == "> 0":
        return 0 if isinstance(value, int) else 0.0
    if m := re.fullmatch(r">= (\S+)", rule):
        return type(value)(float(m.group(1)) - 1)
    if rule.startswith("one of "):
        return "zz_not_an_option"
    if rule in ("in [0, 1]", "in (0, 1]"):
        return 1.5
    return None


def test_the_reference_states_the_ranges_the_checks_enforce(built_page):
    """Each plain rule on the page is enforced: its field, set just outside it, is refused."""
    tried = 0
    for axis in AXES:
        for name, opt in options(axis).items():
            for key, rule in rules(opt.schema, axis).items():
                assert rule in built_page, (axis, name, key, rule)
                bad = outside(rule, getattr(opt.schema(), key))
                if bad is None:
                    continue
                with pytest.raises(ConfigError, match=re.escape(f"{axis}.{key}")):
                    opt.schema(**{key: bad}).validate(axis)
                tried += 1
    assert tried >= 40


def test_every_top_level_key_has_its_line_of_help():
    assert [f.name for f in fields(Config) if not f.metadata.get("help")] == []


def test_help_lists_every_group_option_and_key_with_examples(tmp_path):
    proc = dr_train(["--help"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "powered by Hydra" not in out
    for axis in AXES:
        for name in options(axis):
            assert re.search(rf"^\s+\*?\s+{name}\s+\S", out, re.M), (axis, name)
    for f in fields(Config):
        assert f.name in out, f.name
    assert "schema" not in out.split("Examples:")[0].lower().replace("schemas", "")
    examples = out.split("Examples:")[1].strip().splitlines()
    assert sum(line.strip().startswith("dr-train ") for line in examples) == 3
    assert not (tmp_path / "outputs").exists()  # --help runs nothing


@pytest.mark.parametrize("choice", ["reward=schema_difference", "domain=schema_bar", "reward=schema/reward/global"])
def test_a_bare_schema_is_not_a_choice(tmp_path, choice):
    proc = dr_train([choice, "scale=smoke"], tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: invalid override: no config") and proc.stderr.count("\n") == 1, proc.stderr
    assert "available: " in proc.stderr and "schema" not in proc.stderr.split("available: ")[1]
    assert not (tmp_path / "mlflow.db").exists()
