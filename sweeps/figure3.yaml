# Paper Figure 3: 10 rovers, 10 POIs, 25x25, 3000 generations (Sec. 5.2).
title: "Rovers: 10 rovers, 10 POIs, a 25 x 25 world"  # figure titles
experiment: rover10_paper
rewards: [global, difference, approx_difference]
paper_trials: 150
x: generation
scales:
  smoke: {trials: 2, trials_per_job: 2}
  quick: {trials: 20, trials_per_job: 10}
  paper: {trials: 150, trials_per_job: 10}
