# MLflow on a sqlite file in the working directory; tracking.uri=... points anywhere else.
defaults:
  - schema_sqlite
  - _self_
enabled: true
uri: sqlite:///mlflow.db
experiment: difference-rewards
