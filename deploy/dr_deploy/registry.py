"""Promote a trained run to MLflow's model registry, and find it again by alias."""
from __future__ import annotations

import datetime as _dt
import getpass

REQUIRED = ("checkpoint.npz", "policy_spec.json", "config.yaml")


class DeployError(Exception):
    """A deploy step was refused; the message says why."""


def _client(uri: str):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


def best_run(uri: str, experiment: str, metric: str = "G", mode: str = "max", filter_string: str = ""):
    """The FINISHED run of ``experiment`` with the best final ``metric`` that has a policy."""
    c = _client(uri)
    exp = c.get_experiment_by_name(experiment)
    if exp is None:
        raise DeployError(f"no MLflow experiment named {experiment!r} in {uri}")
    query = " and ".join(q for q in ("attributes.status = 'FINISHED'", filter_string) if q)
    order = f"metrics.`{metric}` {'DESC' if mode == 'max' else 'ASC'}"
    for run in c.search_runs([exp.experiment_id], query, order_by=[order], max_results=200):
        if metric in run.data.metrics and _has_policy(c, run.info.run_id):
            return run
    raise DeployError(f"no finished run of {experiment!r} with metric {metric!r} and a policy checkpoint "
                      f"(only rover CCEA runs have one: promote from a rover sweep, e.g. figure3-<scale>)")


def _has_policy(c, run_id: str) -> bool:
    return set(REQUIRED) <= {a.path for a in c.list_artifacts(run_id)}


def promote(uri: str, name: str = "rover-policy", alias: str = "hardware", run_id: str | None = None,
            experiment: str | None = None, metric: str = "G", mode: str = "max", filter_string: str = "",
            reason: str = ""):
    """Register the run (given, or the best of ``experiment``) as a new version of
    model ``name`` and point ``alias`` at it. Earlier versions and their tags stay."""
    c = _client(uri)
    if run_id is None:
        if experiment is None:
            raise DeployError("give a run id or an experiment to pick the best run from")
        run = best_run(uri, experiment, metric, mode, filter_string)
    else:
        try:
            run = c.get_run(run_id)
        except Exception as e:
            raise DeployError(f"no run {run_id!r} in {uri}") from e
    rid = run.info.run_id
    if run.info.status != "FINISHED":
        raise DeployError(f"run {rid} is {run.info.status}, not FINISHED")
    if not _has_policy(c, rid):
        domain = run.data.tags.get("domain", "")
        what = f"a {domain} run" if domain and domain != "rover" else "a run without a policy checkpoint"
        raise DeployError(f"run {rid} is {what}: only rover CCEA runs carry a policy for robots "
                          f"(needs {', '.join(REQUIRED)}); promote a run of a rover sweep")
    try:
        c.get_registered_model(name)
    except Exception:
        c.create_registered_model(name, description="Rover policies promoted for hardware (dr-deploy)")
    tags = {
        "promoted_by": getpass.getuser(),
        "promoted_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "reason": reason or "(none given)",
        "alias": alias,
        "source_experiment": c.get_experiment(run.info.experiment_id).name,
        "config_digest": run.data.tags.get("config_digest", ""),
        f"metric.{metric}": str(run.data.metrics.get(metric, "")),
    }
    version = c.create_model_version(name, source=f"runs:/{rid}", run_id=rid, tags=tags)
    c.set_registered_model_alias(name, alias, version.version)
    return version


def resolve(uri: str, name: str | None = None, alias: str | None = None, run_id: str | None = None):
    """(run id, model version or None) behind ``name@alias``, or a plain run id."""
    if run_id:
        return run_id, None
    c = _client(uri)
    try:
        v = c.get_model_version_by_alias(name, alias)
    except Exception as e:
        raise DeployError(f"no model version {name}@{alias} in {uri}") from e
    return v.run_id, v


def history(uri: str, name: str) -> list:
    """Every version of ``name``, newest first, with its tags and aliases."""
    c = _client(uri)
    try:
        aliases = c.get_registered_model(name).aliases  # alias -> version
    except Exception as e:
        raise DeployError(f"no registered model {name!r} in {uri}") from e
    versions = sorted(c.search_model_versions(f"name = '{name}'"), key=lambda v: -int(v.version))
    return [(v, sorted(a for a, n in aliases.items() if str(n) == str(v.version))) for v in versions]
