"""Tracking: every trial recorded in MLflow (params, tags, metrics, artifacts)."""
