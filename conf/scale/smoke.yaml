# @package _global_
# Scale preset name; the sizes it sets per domain are in conf/preset/<domain>_smoke.yaml.
scale: smoke
