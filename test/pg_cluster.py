"""A throwaway PostgreSQL cluster for tests: initdb and pg_ctl in a temporary directory, a Unix
socket only (no TCP port), fsync off, stopped and deleted afterwards.

PostgreSQL refuses to run as root: as root the server runs as the `postgres` user that
Debian's package creates (through runuser); as anyone else, as that user. `unavailable()` says
why a cluster cannot be started here (None when it can)."""
from __future__ import annotations

import glob
import os
import pwd
import shutil
import subprocess
import tempfile
from pathlib import Path

DB = "optuna"
USER = "ebert"
MAX_CONNECTIONS = 200


def bin_dir() -> Path | None:
    """The directory of initdb and pg_ctl: on PATH, else Debian's /usr/lib/postgresql/<version>/bin."""
    found = shutil.which("initdb")
    if found and shutil.which("pg_ctl"):
        return Path(os.path.realpath(found)).parent
    versions = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=lambda p: int(Path(p).parts[-3]))
    return Path(versions[-1]).parent if versions else None


def _server_user() -> str | None:
    """The account the server runs as: None for the current user, 'postgres' as root."""
    return "postgres" if os.geteuid() == 0 else None


def unavailable() -> str | None:
    if bin_dir() is None:
        return "PostgreSQL is not installed (no initdb/pg_ctl; `make setup` installs Debian's postgresql as root)"
    if os.geteuid() == 0:
        try:
            pwd.getpwnam("postgres")
        except KeyError:
            return "running as root and there is no 'postgres' user to run the server as"
        if shutil.which("runuser") is None:
            return "running as root and there is no runuser to start the server as 'postgres'"
    try:
        import psycopg2  # noqa: F401 - imported to learn whether the driver loads
    except ImportError:
        return "no PostgreSQL driver for SQLAlchemy (psycopg2-binary, requirements/python.txt)"
    return None


class Cluster:
    def __init__(self):
        self.dir = Path(tempfile.mkdtemp(prefix="ebert-pg-"))        # short: a socket path has <= 107 bytes
        self.data = self.dir / "data"
        self.user = _server_user()
        if self.user:
            entry = pwd.getpwnam(self.user)
            os.chown(self.dir, entry.pw_uid, entry.pw_gid)
        self.bin = bin_dir()

    def _run(self, *argv, timeout=60):
        cmd = [str(self.bin / argv[0]), *argv[1:]]
        if self.user:
            cmd = ["runuser", "-u", self.user, "--"] + cmd
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        if p.returncode != 0:
            log = (self.dir / "log").read_text() if (self.dir / "log").is_file() else ""
            raise RuntimeError(f"{' '.join(argv)}: exit {p.returncode}: {p.stderr.strip()} {log[-2000:]}")
        return p

    def start(self) -> str:
        """Start the cluster; returns the SQLAlchemy URL of its database."""
        self._run("initdb", "-D", str(self.data), "-A", "trust", "-U", USER, "-E", "UTF8", "--no-sync")
        # every process of a study holds its own SQLAlchemy pool (up to 5 + 10 overflow connections):
        # two workers (CLI and worker process each) and the test's poll reach 75 at most
        opts = f"-k {self.dir} -c listen_addresses='' -c fsync=off -c max_connections={MAX_CONNECTIONS}"
        self._run("pg_ctl", "-D", str(self.data), "-o", opts, "-l", str(self.dir / "log"), "-w", "-t", "60", "start")
        self._run("createdb", "-h", str(self.dir), "-U", USER, DB)
        return f"postgresql+psycopg2://{USER}@/{DB}?host={self.dir}"

    def stop(self) -> None:
        try:
            if (self.data / "postmaster.pid").exists():
                self._run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop")
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)
