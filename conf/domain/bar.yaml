# Multi-night El Farol bar problem (paper Sec. 4.1): N agents, K nights, capacity c.
# Values: the schema BarConfig (difference_rewards/domains/configs.py) holds every
# default; `dr-train --cfg job` prints them. Override with domain.<key>=...
defaults:
  - /schema/domain/bar@_here_
  - _self_
