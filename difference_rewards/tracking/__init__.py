"""Tracking: every job recorded in MLflow (params, tags, metrics, artifacts).

``mlflow_store``: the store and one run per job; ``preflight``: refusing a store that
cannot be used, before any compute; ``resume``: which runs hold a job's result and
which died; ``server``: ``dr-tracking-server``, a shared server on PostgreSQL. The
tracking options' schema is ``config.tracking``.
"""
