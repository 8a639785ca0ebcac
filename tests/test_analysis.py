"""Aggregation math on hand-made data; every paper sweep and its notebook at smoke scale."""
import math

import numpy as np
import pandas as pd
import pytest

from conftest import dr_train
from difference_rewards import analysis
from difference_rewards.commands.sweep import dr_train_args, known_sweeps
from difference_rewards.config import check, compose
from difference_rewards.runtime.sweep import expand_sweep


def frame(rows):
    return pd.DataFrame(rows, columns=["reward", "seed", "step", "value"])


def test_mean_and_standard_error():
    curves = frame([("global", 0, 1, 1.0), ("global", 1, 1, 3.0), ("global", 2, 1, 5.0), ("difference", 0, 1, 2.0)])
    s = analysis.mean_sem(curves).set_index("reward")
    assert s.loc["global", "mean"] == 3.0
    assert s.loc["global", "sem"] == pytest.approx(2.0 / math.sqrt(3))  # sigma = 2
    assert s.loc["global", "n"] == 3
    assert math.isnan(s.loc["difference", "sem"])  # one trial: no error bar, not zero


def test_converged_takes_the_tail_of_each_trial():
    rows = [("global", 0, step, float(step)) for step in range(1, 21)]
    conv = analysis.converged(frame(rows), tail=0.1)
    assert conv["value"].iloc[0] == pytest.approx((19 + 20) / 2)


def test_bootstrap_ratio_and_its_interval():
    rng = np.random.default_rng(1)
    num, den = rng.normal(8, 1, 200), rng.normal(10, 1, 200)
    ratio, lo, hi = analysis.bootstrap_ratio(num, den)
    assert ratio == pytest.approx(num.mean() / den.mean())
    assert lo < ratio < hi and hi - lo < 0.05 and lo < 0.8 < hi
    assert all(math.isnan(x) for x in analysis.bootstrap_ratio(np.array([]), den))


def test_no_interval_rests_on_fewer_than_10_trials():
    ratio, lo, hi = analysis.bootstrap_ratio(np.array([1.0, 2.0]), np.array([2.0, 3.0]))
    assert ratio == pytest.approx(1.5 / 2.5) and math.isnan(lo) and math.isnan(hi)
    assert analysis.interval_text(lo, hi, 2) == "n too small (n = 2)"
    full = analysis.bootstrap_ratio(np.arange(1.0, 11.0), np.arange(2.0, 12.0))
    assert analysis.interval_text(full[1], full[2], 10).startswith("[")


def test_an_interval_from_fewer_trials_is_shown_only_when_asked_for():
    num, den = np.array([700.0, 625.0, 708.0, 630.0, 728.0]), np.array([532.0, 428.0, 491.0, 436.0, 546.0])
    assert math.isnan(analysis.bootstrap_ratio(num, den)[1])
    ratio, lo, hi = analysis.bootstrap_ratio(num, den, min_n=5)
    assert lo < ratio < hi and hi - lo > 0.1  # five trials a group: a wide interval, around the ratio
    assert analysis.interval_text(lo, hi, 5, min_n=5).startswith("[")
    assert math.isnan(analysis.bootstrap_ratio(num[:1], den[:1], min_n=0)[1])  # one trial: no interval at all


def test_learning_speed_is_the_first_step_at_90_percent():
    mean = pd.DataFrame({"step": [10, 20, 30, 40], "mean": [1.0, 5.0, 9.0, 10.0]})
    assert analysis.learning_speed(mean, final=10.0) == 30
    assert math.isnan(analysis.learning_speed(mean, final=20.0))


def test_summary_reports_trial_counts_and_never_averages_an_empty_set():
    curves = frame([("global", s, t, 1.0 + t) for s in range(3) for t in (1, 2)] +
                   [("difference", s, t, 2.0 + 2 * t) for s in range(2) for t in (1, 2)])
    out = analysis.summary(curves)
    per = out["per_reward"].set_index("reward")
    assert per.loc["G", "trials"] == 3 and per.loc["D", "trials"] == 2 and per.loc["D_hat", "trials"] == 0
    assert math.isnan(per.loc["D_hat", "converged"])
    ratios = out["ratios"].set_index("ratio")
    assert ratios.loc["D/G", "value"] == pytest.approx(6.0 / 3.0)
    assert math.isnan(ratios.loc["D_hat/D", "value"]) and ratios.loc["D_hat/D", "trials"] == "0/2"


def test_sweep_commands_cover_rewards_times_trials():
    [args] = dr_train_args("figure3", "quick")
    assert "reward=global,difference,approx_difference" in args and "seed=0,10" in args and "trials=10" in args
    assert "tracking.experiment=figure3-quick" in args
    assert "seed=0,25,50,75" in dr_train_args("figure2", "paper")[0]


@pytest.mark.parametrize("sweep", known_sweeps())
def test_every_job_of_every_sweep_spec_composes_and_validates(sweep):
    """Each spec at its paper scale (the hours-long one; the other scales differ in
    trials and budgets only): every job's config, on its first seed, passes the checks
    a worker runs, so no sweep fails on a spec error hours in."""
    jobs = 0
    for multirun in dr_train_args(sweep, "paper"):
        overrides = [o if not o.startswith("seed=") else o.split(",")[0] for o in multirun[1:]
                     if not o.startswith("hydra.")]
        for job in expand_sweep(overrides):
            check(compose(job))
            jobs += 1
    assert jobs >= len(dr_train_args(sweep, "paper"))


@pytest.mark.slow
def test_the_coupled_notebook_plots_each_coupling_and_tables_its_selection(tmp_path, store):
    """Part of the coupled sweep (G and D++ at coupling 1 and 2, smoke scale) through
    `dr-figures coupled`'s notebook: a figure per coupling, converged G and its ratios,
    the trained selection of every reading (D++ only where coupled), the ordering check."""
    from difference_rewards.commands.figures import run_notebook

    proc = dr_train(["-m", "experiment=rover10_coupled", "scale=smoke", "trials=2", "tracking.experiment=coupled-smoke",
                     "reward=global,dpp", "domain.coupling=1,2", "measure.selection_teams=2", f"tracking.uri={store}",
                     f"hydra.sweep.dir={tmp_path / 'sweep'}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = run_notebook("coupled", "smoke", store, str(tmp_path / "out")).parent
    for k in (1, 2):
        assert (out / f"coupled-smoke-k{k}.png").stat().st_size > 1000 and (out / f"coupled-smoke-k{k}.pdf").exists()
    per = pd.read_csv(out / "coupled-smoke-converged.csv").dropna(subset=["converged G"])
    assert sorted(zip(per["coupling"], per["reward"])) == [(1, "Dpp"), (1, "G"), (2, "Dpp"), (2, "G")]
    assert (per["trials"] == 2).all()
    ratios = pd.read_csv(out / "coupled-smoke-ratios.csv")
    assert ratios.loc[ratios.ratio == "Dpp/G", "value"].notna().all()
    sel = pd.read_csv(out / "coupled-smoke-selection-trained.csv")
    assert set(sel.loc[sel.coupling == 2, "reading"]) == {"G", "D", "D++"}
    assert set(sel.loc[sel.coupling == 1, "reading"]) == {"G", "D"} and sel["selection"].between(-1, 1).all()
    assert pd.read_csv(out / "coupled-smoke-selection-fresh.csv").empty  # no fresh runs here
    assert "D++ > D" in (out / "coupled-smoke-table.md").read_text()


def test_factoredness_sweep_runs_D_once_and_D_hat_per_capacity():
    d, d_hat = dr_train_args("factoredness", "quick")
    sizes = "experiment=study_rovers100,study_rovers50,study_rovers20,study_rovers10,study_rovers5"
    for args in (d, d_hat):
        assert sizes in args and "measure.samples=200000" in args and "learner.generations=250" in args
        assert "tracking.experiment=factoredness-quick" in args
    assert "approximator=none" in d and "reward=difference" in d
    assert "reward=approx_difference" in d_hat and "approximator.hidden=4,32" in d_hat
    assert d[-1] != d_hat[-1]  # separate sweep folders


@pytest.mark.slow
def test_converged_by_reads_each_trial_with_its_options(tmp_path, store):
    proc = dr_train(["-m", "scale=smoke", "reward=global", "learner.epsilon=0.05,0.2", "trials=2",
                     f"tracking.uri={store}", "tracking.experiment=readings", f"hydra.sweep.dir={tmp_path / 's'}"],
                    tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    df = analysis.converged_by(store, "readings", ["learner.epsilon"])
    assert sorted(df["learner.epsilon"]) == ["0.05", "0.05", "0.2", "0.2"]
    assert sorted(df["seed"]) == [0, 0, 1, 1] and df["value"].notna().all()


@pytest.mark.slow
def test_factoredness_smoke_study_and_its_notebook(tmp_path, store):
    from difference_rewards.commands.figures import run_notebook

    sizes = "experiment=study_rovers20,study_rovers10,study_rovers5"  # 50 and 100 rovers: most of the time, no new path
    for multirun in dr_train_args("factoredness", "smoke"):
        multirun = [sizes if a.startswith("experiment=") else a for a in multirun]
        proc = dr_train([*multirun[:-1], f"tracking.uri={store}", f"hydra.sweep.dir={tmp_path / multirun[-1][-1]}"],
                        tmp_path)
        assert proc.returncode == 0, proc.stderr[-2000:]
    nb = run_notebook("factoredness", "smoke", store, str(tmp_path / "out"))
    out = nb.parent
    assert (out / "factoredness-smoke.png").stat().st_size > 1000
    pts = pd.read_csv(out / "factoredness-smoke-points.csv")
    assert sorted(pts["size"].unique()) == [5, 10, 20] and sorted(pts["hidden"].unique()) == [4, 32]
    assert (pts["trials"] == 2).all() and (pts["D_trials"] == 2).all()
    assert pts["ratio"].notna().all() and pts["factoredness"].between(0, 1).all()
    corr = pd.read_csv(out / "factoredness-smoke-correlations.csv")
    assert list(corr["correlation"]) == ["pearson", "spearman"] and (corr["points"] == 6).all()
    assert list(corr["factoredness"]) == ["factoredness"] * 2  # uniform states only: none measured on visited


def test_study_ranks_equal_pandas_average_ranks_with_ties_and_nan():
    from difference_rewards.analysis.study import _rank

    x = np.random.default_rng(3).integers(0, 6, 200).astype(float)
    x[::17] = np.nan
    np.testing.assert_array_equal(_rank(x), pd.Series(x).rank().to_numpy())


@pytest.mark.slow
def test_selection_table_prints_each_reading_with_its_ratios_and_selection(tmp_path, store):
    """analysis/selection_table.py on a store with G, D and a fitness-critic run: one row
    each, ratios to G and D with bootstrap intervals, the critic's own selection read
    from its ``selection/FC`` metric."""
    import subprocess
    import sys

    from difference_rewards.config.resources import notebooks_dir

    proc = dr_train(["-m", "experiment=rover10_paper", "reward=global,difference,fitness_critic", "trials=2",
                     "learner.generations=2", "log_every=1", "domain.steps=4", "learner.population_size=3",
                     "measure.selection_teams=2", f"tracking.uri={store}", "tracking.experiment=sel", "progress=off",
                     f"hydra.sweep.dir={tmp_path / 's'}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = subprocess.run([sys.executable, str(notebooks_dir() / "selection_table.py"), store, "sel"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [line.split(" | ") for line in out.stdout.splitlines()[2:]]
    assert [r[1] for r in rows][:2] == ["G", "D"] and rows[2][1].startswith("FC scope=individual")
    assert rows[0][3].startswith("1.00 [") and rows[1][4].startswith("1.00 [")  # each against itself
    assert all("nan" not in r[5] for r in rows), out.stdout  # the critic's own selection was logged


@pytest.mark.slow
def test_learned_difference_analysis_writes_its_curves_ratios_and_fit(tmp_path, store):
    """analysis/learned_difference.py on a bar sweep of G, D and the learned difference:
    a row per reward, its three ratios, the model's fit at the end, and the figure."""
    import subprocess
    import sys
    from pathlib import Path

    proc = dr_train(["-m", "scale=smoke", "reward=global,difference,learned_difference", "trials=2",
                     f"tracking.uri={store}",
                     "tracking.experiment=learned", f"hydra.sweep.dir={tmp_path / 's'}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    script = Path(__file__).resolve().parents[1] / "analysis" / "learned_difference.py"
    out = subprocess.run([sys.executable, str(script), "--experiment", "learned", "--tracking-uri", store,
                          "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.splitlines()
    assert [line.split(" | ")[0] for line in lines if line.startswith(("| G ", "| D ", "| D_learned "))] == \
        ["| G", "| D", "| D_learned"]
    for ratio in ("D_learned/D", "D_learned/G", "D/G"):
        assert any(line.startswith(f"| {ratio} | ") and "n too small (n = 2)" in line for line in lines), out.stdout
    assert any(line.startswith("| model_r2 | ") for line in lines), out.stdout
    assert (tmp_path / "out" / "learned" / "learned.png").stat().st_size > 1000
