# A shared MLflow tracking server (README "Scaling out"; dr-tracking-server starts one).
# The URI comes from $MLFLOW_TRACKING_URI, else the local default; no credentials here.
defaults:
  - schema_server
  - _self_
enabled: true
uri: ${oc.env:MLFLOW_TRACKING_URI,http://127.0.0.1:5000}
experiment: difference-rewards
