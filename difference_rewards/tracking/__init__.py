"""Tracking: every trial recorded in MLflow (params, tags, metrics, artifacts)."""
from ..config.registry import register
from .configs import ServerTrackingConfig, TrackingConfig

register("tracking", "sqlite", TrackingConfig)
register("tracking", "server", ServerTrackingConfig)
