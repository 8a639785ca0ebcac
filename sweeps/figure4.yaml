# Paper Figure 4: 100 rovers, 100 POIs, 50x50, 5000 generations (Sec. 5.3).
title: "Rovers: 100 rovers, 100 POIs, a 50 x 50 world"  # figure titles
experiment: rover100_paper
rewards: [global, difference, approx_difference]
paper_trials: 150
x: generation
scales:
  smoke: {trials: 2, trials_per_job: 2}
  quick: {trials: 2, trials_per_job: 1}
  paper: {trials: 150, trials_per_job: 1}
