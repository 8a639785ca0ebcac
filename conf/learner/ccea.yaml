# Cooperative coevolution (Algorithm 3), paper-notes rows 10-13.
defaults:
  - schema_ccea
  - _self_
generations: 3000
population_size: 25     # k; 2k teams per generation
hidden: 16
init_std: 1.0
mutation_count: 10      # weights mutated per successor
mutation_std: 1.0
epsilon: 0.1            # epsilon-greedy survival
checkpoint_every: 0     # generations between champion checkpoints; 0: only at the end
