# @package _global_
# The paper's sizes and budgets (hours for the rovers); per domain in conf/preset/<domain>_paper.yaml.
scale: paper
