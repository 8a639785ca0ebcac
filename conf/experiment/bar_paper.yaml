# @package _global_
# The paper's Figure 2 setting (Sec. 5.1), one trial: dr-train experiment=bar_paper
defaults:
  - override /domain: bar
  - override /learner: value_table
  - override /scale: paper

tracking:
  experiment: figure2-bar
