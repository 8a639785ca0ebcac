# Factoredness-performance study (Sec. 5.4 and 7): does the factoredness of the
# trained approximations predict how close D_hat comes to D, across system sizes
# and approximator capacities? Every job measures its trained run (measure.*).
# Largest sizes first, so the two workers finish together.
title: "Factoredness and D_hat/D across rover teams and approximator sizes"  # figure titles
experiments: [study_rovers100, study_rovers50, study_rovers20, study_rovers10, study_rovers5]
multiruns:
  - [reward=difference, approximator=none]
  - [reward=approx_difference, "approximator.hidden=4,32"]
# domain=rover up front: the learner becomes ccea before learner.* overrides apply
overrides: [domain=rover, measure.samples=200000]
x: generation
notebook: factoredness_study
scales:
  smoke: {trials: 2, trials_per_job: 2, overrides: [measure.samples=2000]}
  quick: {trials: 5, trials_per_job: 5, overrides: [learner.generations=250, log_every=25]}
  paper: {trials: 20, trials_per_job: 10, overrides: [measure.samples=1000000]}
