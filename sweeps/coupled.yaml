# Tightly coupled rovers and D++ (beyond the paper; docs/coupling.md): 10 rovers at
# coupling 1, 2 and 3 with G, D, D++, the best D_hat reading of the 10-rover readings
# table (one approximator per population, zero counterfactual state) and the learned
# difference. Every training run measures the selection quality of its trained
# populations; the one-generation runs of the last three lines measure the initial ones.
title: "Coupled rovers: 10 rovers, 10 POIs, 25 x 25, observation radius 4"  # figure titles
experiment: rover10_coupled
multiruns:
  - [reward=learned_difference, approximator.neighbours=4, "domain.coupling=3,2,1", measure.selection_teams=8]
  - [reward=approx_difference, approximator.scope=population, "domain.coupling=3,2,1", measure.selection_teams=8]
  - ["reward=dpp,difference,global", "domain.coupling=3,2,1", measure.selection_teams=8]
  - ["reward=dpp,difference,global", "domain.coupling=3,2,1", measure.selection_at=fresh, measure.selection_teams=20,
     learner.generations=1, log_every=1]
  - [reward=approx_difference, approximator.scope=population, "domain.coupling=3,2,1", measure.selection_at=fresh,
     measure.selection_teams=20, learner.generations=1, log_every=1]
  - [reward=learned_difference, approximator.neighbours=4, "domain.coupling=3,2,1", measure.selection_at=fresh,
     measure.selection_teams=20, learner.generations=1, log_every=1]
paper_trials: 10
x: generation
notebook: coupled
scales:
  smoke: {trials: 2, trials_per_job: 2}
  quick: {trials: 5, trials_per_job: 5, overrides: [learner.generations=300]}
  paper: {trials: 10, trials_per_job: 10}
