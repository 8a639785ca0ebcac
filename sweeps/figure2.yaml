# Paper Figure 2: bar problem, 1000 agents, 10 nights, capacity 10 (Sec. 5.1).
title: "The El Farol bar: 1000 agents, 10 nights, capacity 10"  # figure titles
experiment: bar_paper
rewards: [global, difference, approx_difference]
paper_trials: 100
x: step
# per scale: statistical trials per reward, and how many run batched in one job
scales:
  smoke: {trials: 2, trials_per_job: 2}
  quick: {trials: 20, trials_per_job: 10}
  paper: {trials: 100, trials_per_job: 25}
