"""The study folder's database: the study's fingerprint and one row per finished run.

``study.db`` (SQLite, write-ahead log) is the only journal.  A finished run is
one transaction, so a kill, a crash or a full disk leaves every run either whole
or absent, never a partial or a duplicate row (the run index is the primary
key).  ``results.csv`` and ``study.json`` are exports written from it atomically
(a temporary file renamed over the old one), so a reader never sees half a file
either.

The fingerprint is what decides the rows: the resolved config, the grid, the
controllers, the models, the seed and the package version.  ``--resume`` runs
the stored study, never the flags or files given again; ``lock`` keeps a second
process out of a folder while one works in it.

A folder from the earlier CSV journal (``results.csv`` + ``pending.csv``, no
``study.db``) is imported once: every whole row is kept, a partial or damaged
line and whatever followed it in ``results.csv`` are dropped (and rerun).
"""

from __future__ import annotations

import csv
import fcntl
import json
import os
import sqlite3
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Iterator

from herding_ros.study.results import COLUMNS, parse_row

try:
    #: The installed package's version (setup.py), part of every study's fingerprint.
    VERSION = metadata.version('herding_ros')
except metadata.PackageNotFoundError:  # a source tree that was never installed
    VERSION = 'unknown'
DATABASE = 'study.db'
LOCK = 'study.lock'
#: Bumped when the database's layout changes; an older layout is refused by name.
LAYOUT = 1


class StoreError(ValueError):
    """A study folder that cannot be used as asked (held, damaged, another study)."""


def write_atomic(path: Path, write) -> None:
    """Replace ``path`` all at once by what ``write(file)`` writes (or by ``write`` if it
    is a string): a temporary file in the same folder, flushed to disk, then renamed
    over it.  On any error the old file stays."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.')
    try:
        with os.fdopen(fd, 'w', newline='') as fh:
            if isinstance(write, str):
                fh.write(write)
            else:
                write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def recorded_runs(folder: Path) -> int:
    """How many runs the study in ``folder`` has recorded, read-only (another process may
    be running it); 0 where there is no readable study yet."""
    try:
        db = sqlite3.connect(f'file:{Path(folder) / DATABASE}?mode=ro', uri=True)
        try:
            return db.execute('SELECT COUNT(*) FROM runs').fetchone()[0]
        finally:
            db.close()
    except sqlite3.Error:
        return 0


class FolderLock:
    """An exclusive lock on a study folder, held while this process works in it.

    ``flock`` locks die with their process (kill -9 included), so a stale lock
    never needs cleaning up; the holder's pid is written into the file for the
    message another process prints.
    """

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / LOCK
        self._fh = open(self.path, 'a+')
        try:
            fcntl.flock(self._fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._fh.seek(0)
            holder = self._fh.read().strip() or 'unknown'
            self._fh.close()
            raise StoreError(f'{folder} is in use by another process (pid {holder})') from None
        self._fh.seek(0)
        self._fh.truncate()
        self._fh.write(str(os.getpid()))
        self._fh.flush()

    def release(self) -> None:
        if not self._fh.closed:
            self._fh.close()


class StudyStore:
    """study.db of one folder: ``create`` a new study or ``open`` a stored one."""

    def __init__(self, folder: Path, db: sqlite3.Connection) -> None:
        self.folder, self.db = Path(folder), db
        self._done = {i for (i,) in db.execute('SELECT idx FROM runs')}

    # -- opening ---------------------------------------------------------------------------
    @staticmethod
    def _connect(path: Path) -> sqlite3.Connection:
        db = sqlite3.connect(path, isolation_level=None)
        db.execute('PRAGMA journal_mode=WAL')
        db.execute('PRAGMA synchronous=FULL')  # a committed run survives power loss
        return db

    @classmethod
    def create(cls, folder: Path, fingerprint: dict) -> 'StudyStore':
        """A new, empty study in ``folder`` (an old study.db there is replaced)."""
        path = Path(folder) / DATABASE
        for stale in (path, Path(f'{path}-wal'), Path(f'{path}-shm')):
            stale.unlink(missing_ok=True)
        db = cls._connect(path)
        with db:
            db.execute('BEGIN')
            db.execute('CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)')
            db.execute('CREATE TABLE runs (idx INTEGER PRIMARY KEY, row TEXT NOT NULL)')
            db.executemany(
                'INSERT INTO meta VALUES (?, ?)',
                [
                    ('layout', str(LAYOUT)),
                    ('fingerprint', json.dumps(fingerprint)),
                    ('complete', '0'),
                ],
            )
        store = cls(folder, db)
        store.export_fingerprint()
        return store

    @classmethod
    def open(cls, folder: Path) -> 'StudyStore':
        """The stored study of ``folder``; StoreError when there is none or it is unreadable."""
        path = Path(folder) / DATABASE
        if not path.exists():
            raise StoreError(f'{folder} holds no study ({DATABASE} is missing)')
        try:
            db = cls._connect(path)
            meta = dict(db.execute('SELECT key, value FROM meta'))
            if meta.get('layout') != str(LAYOUT):
                raise StoreError(
                    f'{path} has layout {meta.get("layout")!r}; this version reads layout {LAYOUT}'
                )
            store = cls(folder, db)
            store.fingerprint  # noqa: B018 - readable or StoreError now
            return store
        except sqlite3.DatabaseError as exc:
            raise StoreError(f'{path} is not a readable study database ({exc})') from None

    @classmethod
    def has_study(cls, folder: Path) -> bool:
        return (Path(folder) / DATABASE).exists()

    # -- contents --------------------------------------------------------------------------
    def _meta(self, key: str) -> str:
        found = self.db.execute('SELECT value FROM meta WHERE key = ?', (key,)).fetchone()
        if found is None:
            raise StoreError(f'{self.folder / DATABASE} has no {key}')
        return found[0]

    @property
    def fingerprint(self) -> dict:
        try:
            return json.loads(self._meta('fingerprint'))
        except ValueError as exc:
            raise StoreError(f'{self.folder / DATABASE}: damaged fingerprint ({exc})') from None

    @property
    def complete(self) -> bool:
        return self._meta('complete') == '1'

    @property
    def recorded(self) -> int:
        return len(self._done)

    def finished(self, index: int) -> bool:
        return index in self._done

    def add(self, index: int, row: dict) -> None:
        """Record one finished run: one transaction, whole or not at all."""
        with self.db:
            self.db.execute('BEGIN')
            self.db.execute(
                'INSERT INTO runs VALUES (?, ?)',
                (int(index), json.dumps({k: row.get(k) for k in COLUMNS})),
            )
        self._done.add(int(index))

    def mark_complete(self) -> None:
        with self.db:
            self.db.execute('BEGIN')
            self.db.execute("UPDATE meta SET value = '1' WHERE key = 'complete'")

    def rows(self) -> Iterator[dict]:
        """Every recorded row, in task order."""
        for (text,) in self.db.execute('SELECT row FROM runs ORDER BY idx'):
            yield json.loads(text)

    # -- exports ---------------------------------------------------------------------------
    def export_results(self) -> Path:
        """results.csv: every recorded row in task order, replaced atomically."""
        path = self.folder / 'results.csv'

        def write(fh) -> None:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(self.rows())

        write_atomic(path, write)
        return path

    def export_fingerprint(self) -> None:
        """study.json: the fingerprint, for people and tools that read the folder."""
        write_atomic(self.folder / 'study.json', json.dumps(self.fingerprint, indent=2) + '\n')

    def close(self) -> None:
        self.db.close()

    # -- the earlier CSV journal -----------------------------------------------------------
    @classmethod
    def import_csv_journal(cls, folder: Path, fingerprint: dict) -> tuple['StudyStore', int]:
        """A study.db made from an earlier version's results.csv + pending.csv.

        Returns (store, dropped lines).  results.csv held the finished runs 0..k-1 in
        task order, so its rows are trusted up to the first line that does not parse
        whole; pending.csv rows carry their own index.
        """
        kept: dict[int, dict] = {}
        dropped = 0
        results = Path(folder) / 'results.csv'
        if results.exists():
            lines = _csv_lines(results, COLUMNS)
            for index, row in enumerate(lines):
                if row is None:
                    dropped = 1 + sum(1 for _ in lines)
                    break
                kept[index] = row
        pending = Path(folder) / 'pending.csv'
        if pending.exists():
            for row in _csv_lines(pending, ['index'] + COLUMNS):
                if row is None or not isinstance(row.get('index'), int) or row['index'] < 0:
                    dropped += 1
                    continue
                kept.setdefault(row.pop('index'), row)
        store = cls.create(folder, fingerprint)
        with store.db:
            store.db.execute('BEGIN')
            store.db.executemany(
                'INSERT INTO runs VALUES (?, ?)',
                [(i, json.dumps(r)) for i, r in sorted(kept.items())],
            )
        store._done = set(kept)
        pending.unlink(missing_ok=True)
        return store, dropped


def _csv_lines(path: Path, header: list[str]) -> Iterator[dict | None]:
    """Each data line of a CSV journal as a typed row, or None where it is not whole."""
    with open(path, newline='') as fh:
        reader = csv.reader(fh)
        if next(reader, None) != header:
            raise StoreError(f'{path} has other columns than this version reads')
        for fields in reader:
            if len(fields) != len(header):
                yield None
                continue
            try:
                yield parse_row(dict(zip(header, fields)))
            except ValueError:
                yield None
