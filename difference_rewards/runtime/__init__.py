"""Running jobs under Hydra: one job with resume and tracking (``job``), a sweep's
orchestration in the parent process (``sweep``: the store and parent run before the
jobs, the expected jobs, progress, the summary), what a user reads at the end
(``summary``), one holder per job (``lease``) and workers that end with their sweep
(``orphans``)."""
