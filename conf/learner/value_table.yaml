# Stateless value-table RL (Algorithm 2 / Eq. 6), epsilon-greedy (paper-notes row 15).
defaults:
  - schema_value_table
  - _self_
steps: 500000
alpha: 0.1          # alpha2 of the paper
ema: eq             # eq (Eq. 6) | algorithm2 (paper-notes row 1)
exploration: epsilon_greedy   # epsilon_greedy | softmax
epsilon: 0.05
temperature: 0.1    # softmax only
tie_break: 1.0e-6   # initial jitter that breaks ties at random; 0 = literal zero tables
