"""``dr-train``: the Hydra entry point, a thin wrapper over :func:`runtime.job.run_job`.

A sweep runs every job even when some fail; it then names the failed jobs and exits
non-zero. A bad config or an unusable store ends a single run with one line, exit 2.
"""
from __future__ import annotations

import sys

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
    code = 0
    try:
        hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")(_task)()
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    failed = [f for sweep in ACTIVE_SWEEPS for f in summarize_sweep(sweep)]
    if failed and not code:
        code = 1
    sys.exit(code)


if __name__ == "__main__":
    main()
