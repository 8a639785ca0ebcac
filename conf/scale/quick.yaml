# @package _global_
# Minutes: the paper's sizes for fewer steps or generations; per domain in conf/preset/<domain>_quick.yaml.
scale: quick
