"""``dr-train``: the Hydra entry point, a thin wrapper over :func:`runtime.job.run_job`.

A sweep runs every job even when some fail; it then names the failed jobs and exits
non-zero. A bad config or an unusable store ends a single run with one line, exit 2.
"""
from __future__ import annotations

import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from ..config import ConfigError, register_configs
from ..config.resources import conf_dir


def _task(cfg: DictConfig):
    from ..runtime.checkpoints import CheckpointError
    from ..runtime.job import run_job
    from ..tracking.preflight import TrackingStoreError

    hc = HydraConfig.get()
    try:
        return run_job(cfg, hc)
    except (ConfigError, TrackingStoreError, CheckpointError) as e:
        if hc.mode == RunMode.MULTIRUN:
            raise
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


def main() -> None:
    from ..tracking.callbacks import ACTIVE_SWEEPS, summarize_sweep

    try:
        register_configs()
    except ConfigError as e:  # a plugin that does not import
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    _warn_shadowed(sys.argv[1:])
    code = 0
    try:
        hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")(_task)()
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    failed = [f for sweep in ACTIVE_SWEEPS for f in summarize_sweep(sweep)]
    if failed and not code:
        code = 1
    sys.exit(code)


def _warn_shadowed(argv: list[str]) -> None:
    """Say which files of a user's --config-dir are ignored for having a shipped name."""
    from ..config.resources import shadowed

    dirs = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a in ("--config-dir", "-cd")]
    dirs += [a.split("=", 1)[1] for a in argv if a.startswith("--config-dir=")]
    for d in dirs:
        for name in shadowed(d):
            print(f"warning: {d}/{name} has the name of a shipped config, which Hydra reads first, so yours "
                  f"is ignored; give it a new name (for example conf/experiment/my_{Path(name).stem}.yaml)",
                  file=sys.stderr)


if __name__ == "__main__":
    main()
