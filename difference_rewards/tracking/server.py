"""``dr-tracking-server``: a shared MLflow tracking server on PostgreSQL.

    export DR_TRACKING_DB_PASSWORD=...           # never in a committed file
    dr-tracking-server start --dir /srv/dr-tracking --host 0.0.0.0 --port 5000
    dr-train -m tracking=server tracking.uri=http://tracking-host:5000 ...
    dr-tracking-server stop --dir /srv/dr-tracking

``start`` runs a PostgreSQL cluster in ``<dir>/pgdata`` (created on first use, as the
``postgres`` user when started by root, listening on 127.0.0.1 only), creates the
database and role from the environment (``DR_TRACKING_DB_USER``, default ``mlflow``;
``DR_TRACKING_DB_NAME``, default ``mlflow``; ``DR_TRACKING_DB_PASSWORD``, required),
then ``mlflow server`` with that backend store and a served artifact store in
``<dir>/artifacts`` (clients upload and download through the server). With
``--backend-uri-env VAR`` it skips PostgreSQL and uses the existing database whose
URI is in ``$VAR``. Credentials reach mlflow through its environment
(``MLFLOW_BACKEND_STORE_URI``), never its command line. Pids live in ``<dir>/pids.json``;
``stop`` ends both by their pids.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from urllib.parse import quote

from .resume import alive, pid_start


class ServerError(RuntimeError):
    pass


def _pg_bin(name: str) -> str:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}")) or ([shutil.which(name)] if shutil.which(name) else [])
    if not found:
        raise ServerError(f"PostgreSQL's {name} not found: install PostgreSQL (Debian: apt-get install postgresql)")
    return found[-1]


def _as_postgres(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    """Run a PostgreSQL tool; as root, as the ``postgres`` user (PostgreSQL refuses root)."""
    if os.geteuid() == 0:
        cmd = ["runuser", "-u", "postgres", "--", *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


def _check(proc: subprocess.CompletedProcess, what: str) -> None:
    if proc.returncode != 0:
        raise ServerError(f"{what} failed: {proc.stderr.strip() or proc.stdout.strip()}")


def start_postgres(folder: Path, port: int, user: str, password: str, db: str, timeout: float = 60) -> int:
    """Start (initialising if needed) a cluster in ``folder/pgdata``; return the postmaster pid."""
    data, sock = folder / "pgdata", folder / "pgsocket"
    folder.mkdir(parents=True, exist_ok=True)
    sock.mkdir(exist_ok=True)
    sock.chmod(0o700)  # with the socket's own 0700: only the cluster's owner reaches `local ... trust`
    if os.geteuid() == 0:
        shutil.chown(folder, "postgres")
        shutil.chown(sock, "postgres")
        if _as_postgres(["test", "-w", str(folder)]).returncode != 0:
            raise ServerError(f"the postgres user cannot reach {folder} (a parent folder is private); "
                              "choose a --dir it can enter, e.g. under /srv or /tmp")
    if not (data / "PG_VERSION").exists():
        _check(_as_postgres([_pg_bin("initdb"), "-D", str(data), "--auth-local=trust", "--auth-host=scram-sha-256", "-U", "postgres",
                             "--no-instructions"]), "initdb")
        with open(data / "pg_hba.conf", "w") as f:  # local socket (0700 folder and socket): admin; TCP: passwords
            f.write("local all postgres trust\nhost all all 127.0.0.1/32 scram-sha-256\n")
    log = folder / "postgres.log"
    _check(_as_postgres([_pg_bin("pg_ctl"), "-D", str(data), "-l", str(log), "-w", "-t", str(int(timeout)), "-o",
                         f"-p {port} -k {sock} -c unix_socket_permissions=0700 -c listen_addresses=127.0.0.1", "start"]), "pg_ctl start")
    psql = [_pg_bin("psql"), "-h", str(sock), "-p", str(port), "-U", "postgres", "-v", "ON_ERROR_STOP=1", "-tAc"]
    exists = _as_postgres([*psql, f"SELECT 1 FROM pg_roles WHERE rolname = '{user}'"])
    _check(exists, "psql")
    verb = "ALTER" if exists.stdout.strip() == "1" else "CREATE"
    # the password goes in on stdin, so no command line (ps) ever shows it
    sql = f"{verb} ROLE \"{user}\" LOGIN PASSWORD '{password.replace(chr(39), chr(39) * 2)}';"
    _check(_as_postgres(psql[:-1], input=sql), "create role")
    has_db = _as_postgres([*psql, f"SELECT 1 FROM pg_database WHERE datname = '{db}'"])
    if has_db.stdout.strip() != "1":
        _check(_as_postgres([*psql, f"CREATE DATABASE \"{db}\" OWNER \"{user}\""]), "create database")
    return int((data / "postmaster.pid").read_text().split()[0])


def wait_http(url: str, timeout: float, proc: subprocess.Popen | None = None, log: Path | None = None) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            tail = log.read_text()[-2000:] if log and log.exists() else ""
            raise ServerError(f"mlflow server exited with {proc.returncode}:\n{tail}")
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            pass
        time.sleep(0.5)
    raise ServerError(f"{url} did not answer within {timeout:g} s")


def start(folder: Path, host: str = "127.0.0.1", port: int = 5000, pg_port: int = 5433,
          backend_uri_env: str | None = None, timeout: float = 120) -> dict:
    """Start PostgreSQL (unless ``backend_uri_env``) and mlflow server; return the pid record."""
    folder = Path(folder).resolve()
    if (folder / "pids.json").exists() and status(folder)["running"]:
        raise ServerError(f"a server recorded in {folder / 'pids.json'} is still running; stop it first")
    pids: dict = {"host": host, "port": port}
    if backend_uri_env:
        backend = os.environ.get(backend_uri_env)
        if not backend:
            raise ServerError(f"${backend_uri_env} is empty: it must hold the backend store URI")
    else:
        password = os.environ.get("DR_TRACKING_DB_PASSWORD")
        if not password:
            raise ServerError("set DR_TRACKING_DB_PASSWORD (the database password) in the environment")
        user = os.environ.get("DR_TRACKING_DB_USER", "mlflow")
        db = os.environ.get("DR_TRACKING_DB_NAME", "mlflow")
        pids["postgres"] = start_postgres(folder, pg_port, user, password, db)
        pids["pgdata"] = str(folder / "pgdata")
        backend = f"postgresql+psycopg2://{quote(user)}:{quote(password, safe='')}@127.0.0.1:{pg_port}/{quote(db)}"
    artifacts = folder / "artifacts"
    artifacts.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "MLFLOW_BACKEND_STORE_URI": backend, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false",
           "MLFLOW_DISABLE_TELEMETRY": "true"}
    log = folder / "mlflow-server.log"
    mlflow = shutil.which("mlflow") or str(Path(sys.executable).parent / "mlflow")
    cmd = [mlflow, "server", "--host", host, "--port", str(port), "--workers", "1", "--serve-artifacts",
           "--artifacts-destination", str(artifacts)]
    with open(log, "a") as out:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    pids["mlflow"] = proc.pid
    pids["start"] = {k: pid_start(pids[k]) for k in ("mlflow", "postgres") if k in pids}  # tells a reused pid
    (folder / "pids.json").write_text(json.dumps(pids, indent=2))
    try:
        wait_http(f"http://127.0.0.1:{port}/health" if host in ("0.0.0.0", "127.0.0.1") else
                  f"http://{host}:{port}/health", timeout, proc, log)
    except ServerError:
        stop(folder)
        raise
    return pids


def status(folder: Path) -> dict:
    pids = json.loads((Path(folder) / "pids.json").read_text())
    started = pids.get("start", {})
    procs = {k: alive(pids[k], started.get(k)) for k in ("mlflow", "postgres") if k in pids}
    return {"pids": pids, "alive": procs, "running": any(procs.values())}


def stop(folder: Path, timeout: float = 30) -> None:
    """End mlflow server (its whole process group) and PostgreSQL by their recorded pids."""
    folder = Path(folder)
    if not (folder / "pids.json").exists():
        raise ServerError(f"no {folder / 'pids.json'}: nothing recorded to stop")
    try:
        pids = json.loads((folder / "pids.json").read_text())
        started = pids.get("start", {}) if isinstance(pids, dict) else None
        if not isinstance(started, dict):
            raise ValueError("no start times")
    except (OSError, ValueError) as e:
        raise ServerError(f"{folder / 'pids.json'} is not a record this command wrote ({e})") from None
    for key in ("mlflow", "postgres"):
        if pids.get(key) and not isinstance(started.get(key), str) and alive(pids[key]):
            # without the start time a recorded pid may be any process now: never signal it
            raise ServerError(f"{folder / 'pids.json'} records {key} pid {pids[key]} without its start time, so "
                              "the process with that pid cannot be told to be ours; stop the server by hand")
    for key, sig in (("mlflow", signal.SIGTERM), ("postgres", signal.SIGINT)):  # SIGINT: fast shutdown
        pid = pids.get(key)
        if not pid or not alive(pid, started.get(key)):  # gone, or its pid now another process's
            continue
        try:
            os.killpg(pid, sig) if key == "mlflow" else os.kill(pid, sig)
        except ProcessLookupError:
            continue
        deadline = time.monotonic() + timeout
        while alive(pid, started.get(key)) and time.monotonic() < deadline:
            time.sleep(0.2)
        if alive(pid, started.get(key)):
            os.killpg(pid, signal.SIGKILL) if key == "mlflow" else os.kill(pid, signal.SIGKILL)
    (folder / "pids.json").unlink()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="dr-tracking-server", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("command", choices=("start", "stop", "status"))
    ap.add_argument("--dir", type=Path, default=Path("tracking-server"), help="server state (default: %(default)s)")
    ap.add_argument("--host", default="127.0.0.1", help="mlflow server address (0.0.0.0: the whole lab)")
    ap.add_argument("--port", type=int, default=5000)
    ap.add_argument("--pg-port", type=int, default=5433, help="PostgreSQL port (127.0.0.1 only)")
    ap.add_argument("--backend-uri-env", help="use an existing database: the env variable holding its URI")
    args = ap.parse_args(argv)
    try:
        if args.command == "start":
            pids = start(args.dir, args.host, args.port, args.pg_port, args.backend_uri_env)
            print(f"mlflow server on http://{args.host}:{args.port} (pid {pids['mlflow']}), "
                  f"postgres pid {pids.get('postgres', '-')}; state in {args.dir}")
        elif args.command == "stop":
            stop(args.dir)
            print("stopped")
        else:
            print(json.dumps(status(args.dir), indent=2))
    except (ServerError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
