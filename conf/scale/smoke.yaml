# @package _global_
# Seconds: for tests and CI; the sizes it sets per domain are in conf/preset/<domain>_smoke.yaml.
scale: smoke
