# Continuous rover domain (paper Sec. 4.2); the 10-rover setting. Choosing it also
# chooses its learner and approximator (override them after, if you like).
defaults:
  - schema_rover
  - override /learner@_global_.learner: ccea
  - override /approximator@_global_.approximator: mlp
  - _self_
n_rovers: 10
n_pois: 10
world_size: 25.0
steps: 25
delta_min: 1.0          # Eq. 9, read as a lower bound (paper-notes row 5)
move_limit: 1.0
move_clip: norm         # norm | axis (row 8)
start_box: 2.0          # rovers uniform in a 2x2 box at the centre each episode (row 9)
poi_value_low: 1.0
poi_value_high: 1.0
aggregate: sum          # sum | max over t (row 7)
radius: null            # observation radius for G (row 6)
sensor_radius: null     # observation radius for the sensors
