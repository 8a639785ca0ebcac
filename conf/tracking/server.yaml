# A shared MLflow tracking server (README "Scaling out"; dr-tracking-server starts one).
# The URI comes from $MLFLOW_TRACKING_URI, else ServerTrackingConfig's default; no
# credentials here.
defaults:
  - /schema/tracking/server@_here_
  - _self_
