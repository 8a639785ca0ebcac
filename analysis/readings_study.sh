#!/bin/bash
# Issue 17 readings at 10 rovers, 3000 generations, 10 trials, with the selection measure; then 100 rovers
# Usage: STORE=sqlite:///study.db analysis/readings_study.sh; then
#   python analysis/selection_table.py sqlite:///study.db issue17-readings   (and issue17-rover100-1000,
#   issue17-noise, issue17-critic; issue17-fresh with a third argument: fresh)
DR=${DR:-dr-train}
COMMON="experiment=rover10_paper trials=10 measure.selection_teams=20 tracking.experiment=issue17-readings tracking.uri=${STORE:-sqlite:///mlflow.db} progress=off"
set -x
$DR -m $COMMON reward=global,difference approximator=none
$DR -m $COMMON reward=approx_difference approximator.scope=individual,population approximator.counterfactual_state=zero,actual
$DR -m $COMMON reward=approx_difference approximator.signal=local approximator.subtract=after,before approximator.scope=individual,population
$DR -m $COMMON reward=approx_difference approximator.subtract=before approximator.scope=individual,population
$DR -m $COMMON reward=approx_difference approximator.hidden=64 approximator.lr=0.05 approximator.scope=individual,population
$DR -m $COMMON domain.radius=5 domain.sensor_radius=5 reward=global,difference approximator=none
$DR -m $COMMON domain.radius=5 domain.sensor_radius=5 reward=approx_difference approximator.scope=population approximator.signal=broadcast,local
C100="experiment=rover100_paper trials=5 learner.generations=1000 log_every=50 measure.selection_teams=10 tracking.experiment=issue17-rover100-1000 tracking.uri=${STORE:-sqlite:///mlflow.db} progress=off"
$DR -m $C100 reward=global,difference approximator=none
$DR -m $C100 reward=approx_difference approximator.scope=population approximator.signal=broadcast,local
# exploration noise on training actions (learner.action_noise, fused engine); G and D with the same noise are the references
NOISE="experiment=rover10_paper trials=${NOISE_TRIALS:-10} learner.generations=${NOISE_GENERATIONS:-3000} learner.action_noise=0.3 measure.selection_teams=20 tracking.experiment=issue17-noise tracking.uri=${STORE:-sqlite:///mlflow.db} progress=off"
$DR -m $NOISE reward=global,difference approximator=none
$DR -m $NOISE reward=approx_difference approximator.scope=population,individual approximator.signal=local
# local advantage under noise: A_i = G_hat_i(s_i, a_i) - G_hat_i(s_i, 0), the agent's own critic's advantage over the zero move
$DR -m $NOISE reward=approx_difference approximator.scope=population,individual approximator.signal=local approximator.counterfactual_state=actual
# fitness critics (reward=fitness_critic): fitness = max or mean of the agent's critic along its trajectory; G and D references
CRITIC="experiment=rover10_paper trials=10 measure.selection_teams=20 tracking.experiment=issue17-critic tracking.uri=${STORE:-sqlite:///mlflow.db} progress=off"
$DR -m $CRITIC reward=fitness_critic approximator.scope=population,individual reward.aggregate=max,mean
$DR -m $CRITIC reward=global,difference approximator=none
# the selection measure on fresh populations (before any training): every reading above, one generation each
FRESH="experiment=rover10_paper trials=10 learner.generations=1 log_every=1 measure.selection_teams=20 measure.selection_at=fresh tracking.experiment=issue17-fresh tracking.uri=${STORE:-sqlite:///mlflow.db} progress=off"
$DR -m $FRESH reward=global,difference approximator=none learner.action_noise=0,0.3
$DR -m $FRESH reward=approx_difference approximator.scope=individual,population approximator.counterfactual_state=zero,actual
$DR -m $FRESH reward=approx_difference approximator.signal=local approximator.subtract=after,before approximator.scope=individual,population
$DR -m $FRESH reward=approx_difference approximator.subtract=before approximator.scope=individual,population
$DR -m $FRESH reward=approx_difference approximator.hidden=64 approximator.lr=0.05 approximator.scope=individual,population
$DR -m $FRESH learner.action_noise=0.3 reward=approx_difference approximator.scope=population,individual approximator.signal=local approximator.counterfactual_state=zero,actual
$DR -m $FRESH learner.action_noise=0.3 reward=approx_difference approximator.scope=population
$DR -m $FRESH domain.radius=5 domain.sensor_radius=5 reward=global,difference approximator=none
$DR -m $FRESH domain.radius=5 domain.sensor_radius=5 reward=approx_difference approximator.scope=population approximator.signal=broadcast,local
$DR -m $FRESH reward=fitness_critic approximator.scope=population,individual reward.aggregate=max,mean
