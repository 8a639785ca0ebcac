# MLflow on a sqlite file in the working directory (TrackingConfig's default URI);
# tracking.uri=... points anywhere else.
defaults:
  - /schema/tracking/sqlite@_here_
  - _self_
