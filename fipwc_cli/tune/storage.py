"""Where a study lives: an Optuna RDB storage URL, checked before anything is written.

The default is ``sqlite:///<tune.out_dir>/<tune.name>.db`` (a path relative to the working folder).
Any SQLAlchemy URL that Optuna's ``RDBStorage`` accepts works (``postgresql://user@host/db``,
``mysql+pymysql://...``), provided its driver is installed (``postgresql://`` is SQLAlchemy's psycopg 3
dialect, installed by the ``dev`` extra as ``psycopg[binary]``; tested against a real server in
``tests/test_tune_postgres.py``). A server URL is connected to once before anything is written, so a server
that is down or a wrong host, user, password or database is refused in one line. Several processes may share
one storage: Optuna hands each trial a unique number and every write is a transaction (on SQLite an
``IMMEDIATE`` one, so two processes never take the same queued trial: :func:`_immediate_transactions`). A
password in the URL is never printed or written by fipwc (:func:`shown`), but Hydra's ``.hydra/`` files keep the
command line: prefer libpq's ``~/.pgpass`` or ``PGPASSWORD`` to a password in the URL.
"""

from __future__ import annotations

import datetime
import os
import time
from pathlib import Path

from omegaconf import DictConfig

from fipwc_cli.errors import ConfigError

CONNECT_TIMEOUT_S = 10  # seconds the up-front connection to a database server may take
SQLITE_TIMEOUT_S = 60  # seconds a writer waits for another process's lock before failing
SCHEMA_RETRIES = 5  # attempts to open a storage whose schema another process may be creating
# A running trial records a heartbeat every HEARTBEAT_S; one silent for GRACE_S (its process was killed) is
# failed when the next trial of any process starts, and re-queued with the same parameters (up to MAX_RETRY times).
HEARTBEAT_S = 5
GRACE_S = 30
MAX_RETRY = 3


def storage_url(cfg: DictConfig) -> str:
    t = cfg.tune
    return str(t.storage) if t.storage else f"sqlite:///{Path(str(t.out_dir)) / str(t.name)}.db"


def shown(url: str) -> str:
    """``url`` as fipwc prints and writes it: its password, if any, as ``***``."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    try:
        u = make_url(url)
    except (ArgumentError, ValueError):
        return url
    return u.render_as_string(hide_password=True) if u.password else url


def sqlite_path(url: str) -> Path | None:
    """The database file of a ``sqlite://`` URL (None for other back-ends)."""
    from sqlalchemy.engine import make_url

    u = make_url(url)
    return Path(u.database) if u.get_backend_name() == "sqlite" and u.database else None


def check_storage(url: str) -> None:
    """A one-line :class:`ConfigError` unless ``url`` is a storage Optuna can open and write.

    Checked without creating anything: the URL parses, names a SQLAlchemy dialect whose driver imports,
    and, for SQLite, names a file (not ``:memory:``, which no second process or rerun could see) in a
    folder that can be created and written; any other back-end is connected to once (:func:`_check_connects`).
    """
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    hint = "pass e.g. tune.storage=sqlite:///outputs/tune/pd.db or postgresql://user@host/db"
    try:
        u = make_url(url)
    except (ArgumentError, ValueError):
        raise ConfigError(f"tune.storage={url!r} is not a database URL; {hint}") from None
    url = shown(url)  # no password in any message
    try:
        dialect = u.get_dialect()
        dialect.import_dbapi()
    except NoSuchModuleError:
        raise ConfigError(f"tune.storage={url!r}: unknown database back-end {u.drivername!r}; {hint}") from None
    except ImportError as e:
        raise ConfigError(f"tune.storage={url!r}: its driver is not installed ({e}); install it or {hint}") from None
    if u.get_backend_name() != "sqlite":
        return _check_connects(url, u)
    if not u.database or u.database == ":memory:":
        raise ConfigError(f"tune.storage={url!r} is an in-memory SQLite database, which a rerun cannot continue; "
                          f"{hint}")
    p = Path(u.database).absolute()
    if p.exists():
        if not p.is_file():
            raise ConfigError(f"tune.storage={url!r}: {p} is not a file; {hint}")
        if not os.access(p, os.R_OK | os.W_OK):
            raise ConfigError(f"tune.storage={url!r}: {p} is not writable; {hint}")
        return
    from fipwc_cli.paths import check_writable

    try:
        check_writable(str(p.parent), "tune.storage")
    except ConfigError:
        raise ConfigError(f"tune.storage={url!r} is not writable (cannot create {p}); {hint}") from None


def _check_connects(url: str, u) -> None:
    """A one-line :class:`ConfigError` naming ``url`` (its password hidden), the driver's own error and the fix,
    unless the database server at ``u`` (``url`` parsed) accepts a connection (within :data:`CONNECT_TIMEOUT_S`)."""
    import sqlalchemy as sa
    from sqlalchemy.exc import SQLAlchemyError

    args = {"connect_timeout": CONNECT_TIMEOUT_S} if u.get_backend_name() in ("postgresql", "mysql") else {}
    engine = sa.create_engine(u, connect_args=args, poolclass=sa.pool.NullPool)
    try:
        with engine.connect():
            pass
    except SQLAlchemyError as e:
        why = " ".join(str(getattr(e, "orig", None) or e).split())  # the driver's message, on one line
        if u.password:
            why = why.replace(str(u.password), "***")
        raise ConfigError(f"tune.storage={url!r} does not connect "
                          f"({why}); start the database server or fix the URL's host, port, user, password or "
                          f"database (create it first, e.g. `createdb NAME`), or pass "
                          f"tune.storage=sqlite:///outputs/tune/pd.db") from None
    finally:
        engine.dispose()


def open_storage(url: str):
    """Optuna's RDB storage for ``url`` (a SQLite file and its folder are created)."""
    import optuna

    kw = {}
    p = sqlite_path(url)
    if p is not None:
        p.absolute().parent.mkdir(parents=True, exist_ok=True)
        # Processes sharing the file queue on its lock instead of failing at once.
        kw = {"connect_args": {"timeout": SQLITE_TIMEOUT_S}}
    import warnings

    from sqlalchemy.exc import SQLAlchemyError

    beat = {"heartbeat_interval": HEARTBEAT_S, "grace_period": GRACE_S}
    retry = getattr(optuna.storages, "RetryHeartbeatStaleTrialCallback", None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if retry is not None:
            beat["heartbeat_stale_trial_callback"] = retry(max_retry=MAX_RETRY)
        else:  # Optuna < 5
            beat["failed_trial_callback"] = optuna.storages.RetryFailedTrialCallback(max_retry=MAX_RETRY)

    for attempt in range(SCHEMA_RETRIES):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                storage = optuna.storages.RDBStorage(url, engine_kwargs=kw, **beat)
            if p is not None:
                _immediate_transactions(storage.engine)
            return storage
        except SQLAlchemyError:
            # Two processes opening a new file at once both create the schema; the loser's insert of the
            # schema version fails (UNIQUE constraint, seen in CI). The winner's schema is then there.
            if attempt == SCHEMA_RETRIES - 1:
                raise
            time.sleep(0.2 * (attempt + 1))
    raise AssertionError("unreachable")


def _immediate_transactions(engine) -> None:
    """Make every transaction on the SQLite ``engine`` take the database's write lock as it begins.

    Optuna takes a waiting trial (an enqueued one, such as the baseline or a re-queued stale trial) by reading
    its state and then writing RUNNING in one transaction, with ``SELECT ... FOR UPDATE``. SQLite ignores
    ``FOR UPDATE``, and Python's sqlite3 driver begins a transaction only at the first write, so two processes
    could both read WAITING and both take the trial: the second to finish it then died with "Cannot tell a
    COMPLETE trial" (seen in CI with ``tune.n_jobs=2``; a known Optuna race with enqueued trials).
    ``BEGIN IMMEDIATE`` makes the read and the write one locked step (SQLAlchemy's recipe for pysqlite
    transactions); the others wait on the lock for up to :data:`SQLITE_TIMEOUT_S`.
    """
    from sqlalchemy import event

    @event.listens_for(engine, "connect")
    def _no_driver_transactions(dbapi_connection, record) -> None:
        dbapi_connection.isolation_level = None  # the driver's own implicit BEGIN is off: ours below is the one

    @event.listens_for(engine, "begin")
    def _begin_immediate(conn) -> None:
        conn.exec_driver_sql("BEGIN IMMEDIATE")

    engine.dispose()  # the connections opened while the schema was checked predate the listeners


def fail_stale_trials(study) -> list[int]:
    """Fail the trials of killed processes and re-queue them (:data:`MAX_RETRY` times), as Optuna's
    ``fail_stale_trials`` does, and also the RUNNING trials that never sent a heartbeat: Optuna records the first
    beat as the trial starts, so a trial with none whose start is more than :data:`GRACE_S` old was killed in
    between (Optuna's own check skips it, and a study whose baseline died so would never finish). Returns the
    numbers of the trials failed here (the silent ones).
    """
    import copy
    import warnings

    import optuna
    from optuna.storages._rdb import models
    from optuna.storages._rdb.storage import _create_scoped_session
    from sqlalchemy import orm

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    st = study._storage
    rdb = getattr(st, "_backend", st)  # a study's storage is Optuna's cache around the RDB storage
    if not isinstance(rdb, optuna.storages.RDBStorage) or rdb.get_heartbeat_interval() is None:
        return []
    now = datetime.datetime.now()  # datetime_start is written by Optuna with datetime.now() in the trial's process
    with _create_scoped_session(rdb.scoped_session) as session:
        running = (session.query(models.TrialModel).options(orm.selectinload(models.TrialModel.heartbeats))
                   .filter(models.TrialModel.state == optuna.trial.TrialState.RUNNING)
                   .filter(models.TrialModel.study_id == study._study_id).all())
        silent = [t.trial_id for t in running if not t.heartbeats and t.datetime_start is not None
                  and (now - t.datetime_start).total_seconds() > GRACE_S]
    failed = []
    for tid in silent:
        try:
            if st.set_trial_state_values(tid, state=optuna.trial.TrialState.FAIL):
                failed.append(tid)
        except optuna.exceptions.UpdateFinishedTrialError:  # another process failed it first
            pass
    retry = rdb.get_heartbeat_stale_trial_callback()
    for tid in failed:
        if retry is not None:
            retry(study, copy.deepcopy(st.get_trial(tid)))
    return [st.get_trial(tid).number for tid in failed]
