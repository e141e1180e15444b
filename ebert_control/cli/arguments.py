"""Checks of command-line values the tools share (each refusal a UsageError naming the value)."""
from __future__ import annotations

from ..errors import UsageError

STORAGE_DIALECTS = ("sqlite", "postgresql", "mysql", "oracle", "mssql")   # the RDB back-ends Optuna supports


def check_storage(url: str) -> str:
    """An Optuna RDB URL (dialect[+driver]://...) of a database Optuna can use, checked before any trial."""
    scheme, sep, _ = url.partition("://")
    if not sep or scheme.split("+")[0] not in STORAGE_DIALECTS:
        raise UsageError(f"--storage {url}: not a usable database URL (dialect {scheme.split('+')[0] or '?'!r}; "
                         f"known: {', '.join(STORAGE_DIALECTS)}); e.g. sqlite:///out/sim/optuna.db or "
                         "postgresql://user@host/db")
    return url
