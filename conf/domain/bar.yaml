# Multi-night El Farol bar problem (paper Sec. 4.1): N agents, K nights, capacity c.
defaults:
  - schema_bar
  - _self_
n_agents: 1000
n_nights: 10
capacity: 10.0
