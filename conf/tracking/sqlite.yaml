# MLflow on a sqlite file in the working directory (TrackingConfig's default URI);
# tracking.uri=... points anywhere else.
defaults:
  - schema_sqlite
  - _self_
