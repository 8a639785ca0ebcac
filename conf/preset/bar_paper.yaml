# @package _global_
# Paper Sec. 5.1: 1000 agents, 10 nights, capacity 10, 500,000 steps, a point every
# 1000 steps: exactly the schema defaults (BarConfig, ValueTableConfig, Config), so
# this budget changes nothing.
