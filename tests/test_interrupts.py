"""An interrupt waits for a tracking-store call to end (base/interrupts.py)."""
import subprocess
import sys

import pytest

from difference_rewards.base.interrupts import atomic, interrupt


def test_an_interrupt_outside_a_store_call_is_raised_at_once():
    with pytest.raises(KeyboardInterrupt):
        interrupt(KeyboardInterrupt())


def test_an_interrupt_in_a_store_call_is_raised_when_the_call_ends():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with atomic():
            with atomic():
                interrupt(KeyboardInterrupt())
                done.append("inner")
            done.append("outer")  # nested: held to the outermost block's end
    assert done == ["inner", "outer"]
    with atomic():  # nothing left held
        done.append("next")


def test_a_second_interrupt_while_one_is_held_is_raised_at_once():
    with pytest.raises(SystemExit):
        with atomic():
            interrupt(KeyboardInterrupt())
            interrupt(SystemExit(1))
            pytest.fail("the second interrupt did not stop the block")
    with atomic():
        pass  # and the first is not raised later


# a real Ctrl-C (SIGINT) delivered in the middle of log_batch's transaction, right after
# its INSERT: with it held, the batch is written and the run then closes KILLED; raised
# there, the batch was lost (and at other moments the sqlite file stayed locked, so the
# run could not be closed: a killed sweep under load left its runs RUNNING)
SCRIPT = r"""
import os, signal, sys
from sqlalchemy import event
from mlflow.entities import Metric
from difference_rewards.base.interrupts import hold_ctrl_c
from difference_rewards.tracking.mlflow_store import client
hold_ctrl_c()
uri = "sqlite:///" + sys.argv[1]
c = client(uri)
run = c.create_run(c.create_experiment("e")).info.run_id
engine = c._tracking_client.store.engine
fired = []
def fire(conn, cursor, statement, *rest):
    if statement.lstrip().upper().startswith("INSERT INTO METRICS") and not fired:
        fired.append(1)
        os.kill(os.getpid(), signal.SIGINT)
event.listen(engine, "after_cursor_execute", fire)
try:
    c.log_batch(run, metrics=[Metric("G", 1.5, 0, 0)])
    print("not interrupted")
except KeyboardInterrupt:
    client(uri).set_terminated(run, "KILLED")
    print("interrupted after the call")
"""


def test_ctrl_c_inside_a_store_call_lets_the_call_finish(tmp_path):
    from mlflow.tracking import MlflowClient

    db = tmp_path / "mlflow.db"
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(db)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == "interrupted after the call"
    c = MlflowClient(f"sqlite:///{db}")
    (run,) = c.search_runs([c.get_experiment_by_name("e").experiment_id])
    assert run.info.status == "KILLED"
    assert [m.value for m in c.get_metric_history(run.info.run_id, "G")] == [1.5]


def test_a_strict_block_holds_a_second_interrupt_too():
    """The store's schema creation: a second Ctrl-C inside it broke the file for good."""
    done = []
    with pytest.raises(KeyboardInterrupt):
        with atomic(strict=True):
            interrupt(KeyboardInterrupt())
            interrupt(KeyboardInterrupt())
            done.append("finished")
    assert done == ["finished"]


def test_the_store_client_copies_and_pickles(tmp_path):
    import copy
    import pickle

    from difference_rewards.tracking.mlflow_store import client

    c = client(f"sqlite:///{tmp_path / 'mlflow.db'}")
    assert copy.copy(c).tracking_uri == pickle.loads(pickle.dumps(c)).tracking_uri == c.tracking_uri
