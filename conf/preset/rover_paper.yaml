# @package _global_
# Paper Sec. 5.2: population 25, 25 steps, 3000 generations (the schema defaults;
# 100 rovers: 5000, from its pinned experiment); a point every 10 generations.
log_every: 10
