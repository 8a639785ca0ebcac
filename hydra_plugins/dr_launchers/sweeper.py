"""Hydra's basic sweeper, made fit for sweeps of thousands of jobs (difference_rewards.config.jobs,
difference_rewards.cluster.listing)."""
import logging

from difference_rewards.cluster.listing import FirstJobsListed
from difference_rewards.config.jobs import check_jobs_compose
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

# the launchers' loggers that list each job they launch
LISTING_LOGGERS = ("hydra_plugins.hydra_joblib_launcher._core", "difference_rewards.cluster.launch")


class Sweeper(BasicSweeper):
    """``hydra/sweeper=checked`` (the default): that every job composes is checked at one
    composition per distinct set of config-group choices, not one per job, so a
    5000-seed sweep starts its first job in seconds, and one job that does not compose
    still refuses the sweep before any runs; the launcher lists the first jobs of a
    batch, then their count."""

    def validate_batch_is_legal(self, batch):
        check_jobs_compose(self.hydra_context.config_loader, self.config, batch)
        for name in LISTING_LOGGERS:
            logger = logging.getLogger(name)
            for old in [f for f in logger.filters if isinstance(f, FirstJobsListed)]:
                logger.removeFilter(old)
            logger.addFilter(FirstJobsListed(len(batch)))
