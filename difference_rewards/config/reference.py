"""The configuration reference and ``dr-train --help``, generated from what the code
enforces: the registry (groups, options, capabilities), the schemas (fields, types,
defaults, the docstrings that describe them) and the checks each schema's
``validate`` runs (allowed ranges, noted by :func:`options.checks.recording`).
Nothing here is written twice, so neither page can drift from the code."""
from __future__ import annotations

import re
from dataclasses import MISSING, Field, fields
from pathlib import Path

from ..options import AXES, checks, options
from .resources import conf_dir
from .schema import SCALES, Config

# dr-train's pinned groups that are not registered axes: a file per choice in conf/
FILE_GROUPS = {"scale": "the budget for the chosen domain (conf/preset/<domain>_<scale>.yaml)",
               "experiment": "a pinned published setting (conf/experiment/)"}
EXAMPLES = (
    ("dr-train scale=smoke", "a job of seconds: the bar, D_hat, one trial"),
    ("dr-train domain=rover reward=difference seed=3 trials=4", "10 rovers learning from D, four trials batched"),
    ("dr-train -m reward=global,difference,approx_difference seed=0,1,2", "a sweep: 9 jobs, two at a time"),
)
_NAMES = r"``\w+``(?: / ``\w+``)*(?: \([^)]*\))?:"
_FIELD_DOC = re.compile(rf"({_NAMES})\s*(.*?)(?=\s{_NAMES}|\n\n|\Z)", re.S)
_SENTENCE_END = re.compile(r"(?<!Sec)(?<!Eqs)(?<!Eq)(?<!Alg)(?<!al)(?<!e\.g)(?<!i\.e)\.(?:\s|$)")


def sentence(text: str) -> str:
    """The first sentence of ``text`` (a paragraph), without its full stop."""
    text = " ".join(text.split())
    end = _SENTENCE_END.search(text)
    return text[:end.start()] if end else text.rstrip(".")


def summary(schema: type) -> str:
    """The first sentence of a schema's docstring."""
    return sentence((schema.__doc__ or "").strip().split("\n\n")[0]).replace("``", "`")


def _short(text: str, width: int = 86) -> str:
    return text if len(text) <= width else text[:width - 3].rstrip(" ,;:(") + "..."


def field_docs(schema: type) -> dict[str, str]:
    """Field descriptions from the schema's docstrings (``name``: what it does)."""
    docs: dict[str, str] = {}
    for cls in reversed(schema.__mro__):
        for names, text in _FIELD_DOC.findall(cls.__doc__ or ""):
            for name in re.findall(r"``(\w+)``", names.split("(")[0]):
                docs[name] = " ".join(text.split()).replace("|", "\\|")
    return docs


def rules(schema: type, prefix: str) -> dict[str, str]:
    """``{field: allowed values}`` of the checks the schema's ``validate`` runs on its defaults."""
    with checks.recording() as noted:
        schema().validate(prefix)
    return {k[len(prefix) + 1:]: v for k, v in noted.items() if k.startswith(prefix + ".")}


def default(f: Field):
    if f.default is not MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not MISSING else None


def _value(v) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return str(v).lower()
    return f"{v:g}" if isinstance(v, float) else str(v)


def file_choices(group: str) -> dict[str, str]:
    """A file group's choices and the first comment line of each (scale: the smoke..paper order)."""
    folder = Path(conf_dir()) / group
    found = {}
    for path in sorted(folder.glob("*.yaml")):
        lines = [ln for ln in path.read_text().splitlines() if "@package" not in ln]
        comments = []
        for ln in lines:  # the leading comment
            if not ln.startswith("#"):
                break
            comments.append(ln.lstrip("#").strip())
        found[path.stem] = sentence(" ".join(comments))
    if group == "scale":
        found = {s: found.get(s, "") for s in SCALES}
    return found


def top_level_keys() -> list[tuple[str, str, str, str]]:
    """(key, type, default, help) of every top-level key that is not a group."""
    return [(f.name, str(f.type), _value(default(f)), f.metadata.get("help", ""))
            for f in fields(Config) if f.name not in AXES and f.name != "measure"]


def capability_rules() -> list[str]:
    """The cross-group rules ``validate`` enforces, in words, from the registrations."""
    out = []
    domains = options("domain")
    counterfactual = [n for n, o in domains.items() if o.has_counterfactual]
    for n, o in options("reward").items():
        if o.needs_counterfactual:
            out.append(f"reward={n} needs the domain's analytic counterfactual: domain {' or '.join(counterfactual)}")
        if o.needs_approximator:
            out.append(f"reward={n} needs a private approximator (not approximator=none)")
        if o.domains:
            out.append(f"reward={n} works on domain {', '.join(o.domains)} only")
    for axis in ("learner", "approximator"):
        for n, o in options(axis).items():
            served = "any domain" if "*" in o.domains else "domain " + ", ".join(o.domains)
            out.append(f"{axis}={n} serves {served}")
    for n, o in options("learner").items():
        out.append(f"learner={n} runs on " + ("cpu only (numpy)" if o.backend == "numpy" else "cpu or cuda (torch)"))
    return out


def _defaults() -> dict[str, str]:
    """The option each group starts at (the Python defaults of Config, which are conf/config.yaml's)."""
    cfg = Config()
    return {axis: getattr(cfg, axis).name for axis in AXES} | {"scale": cfg.scale}


def help_text() -> str:
    """``dr-train --help``: each group with its options, the top-level keys, examples."""
    picked = _defaults()
    lines = ["dr-train: train one job (or a sweep, with -m) of the difference-rewards platform.", "",
             "usage: dr-train [GROUP=OPTION ...] [KEY=VALUE ...]      one job",
             "       dr-train -m KEY=A,B ...                           a sweep (every combination)", "",
             "Groups (one option each; * marks the default):"]
    for axis in AXES:
        lines.append(f"  {axis}")
        for n, o in options(axis).items():
            mark = "*" if picked.get(axis) == n else " "
            lines.append(f"   {mark} {n:<22} {_short(summary(o.schema).replace('`', ''))}")
    for group, what in FILE_GROUPS.items():
        lines.append(f"  {group}: {what}")
        for n, text in file_choices(group).items():
            mark = "*" if picked.get(group) == n else " "
            lines.append(f"   {mark} {n:<22} {_short(text)}")
    lines += ["", "Top-level keys (KEY=VALUE; default in brackets):"]
    for key, _, value, text in top_level_keys():
        lines.append(f"  {key:<24} {text} [{value}]")
    lines += ["  measure.<field>          factoredness / learnability after training (dr-factoredness; measure.samples > 0)",
              "", "Each option's settings: GROUP.FIELD=VALUE (e.g. learner.steps=20000, domain.n_rovers=100);",
              "every value a command would use: dr-train <overrides> --cfg job",
              "the full reference (every field, default and allowed range): docs, Configuration reference", "",
              "Examples:"]
    for cmd, what in EXAMPLES:
        lines.append(f"  {cmd:<66} # {what}")
    lines += ["", "Hydra's own flags (--cfg, --config-dir, --multirun, ...): dr-train --hydra-help"]
    return "\n".join(lines)


def reference_markdown() -> str:
    """The configuration reference page of the docs."""
    picked = _defaults()
    out = ["# Configuration reference", "",
           "Generated from the option registry, the schemas and their checks when the docs are built "
           "(`difference_rewards/config/reference.py`): every group, option, field, default and allowed "
           "range that `dr-train` accepts. Set a field with `GROUP.FIELD=VALUE`; "
           "`dr-train <overrides> --cfg job` prints every value a command would use.", ""]
    for axis in AXES:
        out += [f"## `{axis}`", "", f"Default: `{axis}={picked[axis]}`.", ""]
        for n, o in options(axis).items():
            out += [f"### `{axis}={n}`", "", summary(o.schema) + ".", ""]
            caps = []
            if axis == "reward":
                caps.append(f"label in tables and plots: `{o.label}`")
            if o.domains:
                caps.append("serves any domain" if "*" in o.domains else f"domains: {', '.join(o.domains)}")
            if o.needs_approximator:
                caps.append("needs a private approximator")
            if o.needs_counterfactual:
                caps.append("needs the domain's analytic counterfactual")
            if axis == "domain":
                caps.append("analytic D: " + ("yes" if o.has_counterfactual else "no"))
            if axis == "learner":
                caps.append(f"backend: {o.backend}")
            if caps:
                out += ["Capabilities: " + "; ".join(caps) + ".", ""]
            out += _field_table(o.schema, axis)
    out += ["## `measure`", "", summary(Config.__dataclass_fields__["measure"].default_factory) + ".", ""]
    out += _field_table(Config.__dataclass_fields__["measure"].default_factory, "measure")
    for group, what in FILE_GROUPS.items():
        out += [f"## `{group}`", "", what[0].upper() + what[1:] + ".", "", "| option | what it is |", "|---|---|"]
        out += [f"| `{group}={n}` | {text} |" for n, text in file_choices(group).items()] + [""]
    out += ["## Top-level keys", "", "| key | type | default | what it does |", "|---|---|---|---|"]
    out += [f"| `{k}` | `{t}` | `{v}` | {h} |" for k, t, v, h in top_level_keys()]
    out += ["", "## Rules across groups", "", "Checked before any compute; a config that breaks one is "
            "refused in one line naming the field.", ""]
    out += [f"- `{r.split(' ', 1)[0]}` {r.split(' ', 1)[1]}" for r in capability_rules()]
    return "\n".join(out) + "\n"


def _field_table(schema: type, prefix: str) -> list[str]:
    docs, allowed = field_docs(schema), rules(schema, prefix)
    rows = [f"| `{prefix}.{f.name}` | `{f.type}` | `{_value(default(f))}` | {allowed.get(f.name, '')} | "
            f"{docs.get(f.name, '').replace('``', '`')} |" for f in fields(schema) if f.name != "name"]
    if not rows:
        return ["No settings of its own.", ""]
    return ["| field | type | default | allowed | what it does |", "|---|---|---|---|---|", *rows, ""]
