"""Fast evaluation of CasADi functions: C code generation with a disk cache, buffers.

A plain ``Function`` call costs ~100 us of Python/CasADi overhead per tick.  Two
things remove it: generated C compiled once with the machine's gcc (cached on
disk by the hash of the source, so later processes load it in milliseconds), and
``Function.buffer()``, which evaluates straight into preallocated numpy arrays.
Without a compiler the same buffers run on CasADi's virtual machine.

A library is loaded into the process, so the cache is trusted only as far as it
is private: the folder must be the user's own, not a symlink, and not writable
by others (it is created 0700).  Each library's record is an HMAC-SHA256 of its
bytes under a key kept outside the cache (``cache_key_path``, 0600, made on first
use), so a library planted with a record of its own is not trusted: forging one
needs the key, not write access to the cache.  A library is read once, checked
against its record, and the checked bytes are what gets loaded (a private copy),
so a file truncated or swapped after the check is never mapped; anything that
fails the check is rebuilt.  What this does not stop: a process running as the
same user, which can read the key (README says so).
"""

from __future__ import annotations

import atexit
import fcntl
import hashlib
import hmac
import logging
import os
import secrets
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

LOG = logging.getLogger(__name__)

#: Graphs with more SX instructions than this are not compiled: gcc time grows
#: faster than linearly with an unrolled graph (minutes at 50 x 10 flocks).
COMPILE_MAX_INSTRUCTIONS = 400_000


#: A library's record (beside it): the HMAC of its bytes.
RECORD = '.hmac'

_PRIVATE_FALLBACK: list[Path] = []


def cache_dir() -> Path:
    """Where compiled libraries live: $HERDING_ROS_CACHE or ~/.cache/herding_ros."""
    root = os.environ.get('HERDING_ROS_CACHE') or os.path.join(
        os.path.expanduser('~'), '.cache', 'herding_ros'
    )
    return Path(root)


def _private(path: Path) -> bool:
    """The user's own, not a symlink, writable by nobody else."""
    try:
        st = os.lstat(path)
    except OSError:
        return False
    return (
        not path.is_symlink()
        and st.st_uid == os.getuid()
        and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
    )


def private_cache_dir() -> Path:
    """cache_dir(), created 0700; a private temporary folder if it cannot be trusted."""
    root = cache_dir()
    try:
        root.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        pass
    if _private(root):
        return root
    if not _PRIVATE_FALLBACK:
        LOG.warning(
            'compiled-code cache %s is not private (owner, symlink or permissions): '
            'using a private temporary folder for this process',
            root,
        )
        _PRIVATE_FALLBACK.append(Path(tempfile.mkdtemp(prefix='herding_ros_cache_')))
    return _PRIVATE_FALLBACK[0]


def cache_key_path() -> Path:
    """The record key: $HERDING_ROS_CACHE_KEY, or ~/.config/herding_ros/cache.key (outside
    the cache folder, so write access to the cache alone cannot forge a record)."""
    return Path(
        os.environ.get('HERDING_ROS_CACHE_KEY')
        or os.path.join(os.path.expanduser('~'), '.config', 'herding_ros', 'cache.key')
    )


_KEY: dict[Path, bytes] = {}


def _key() -> bytes:
    """The record key, made (32 random bytes, 0600) on first use.  A key file that is not
    private is not used: a per-process key then trusts only this process's own builds."""
    path = cache_key_path()
    if path in _KEY:
        return _KEY[path]
    key = None
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
            with os.fdopen(fd, 'wb') as fh:
                fh.write(secrets.token_bytes(32))
        except FileExistsError:
            pass
        if _private(path) and not os.lstat(path).st_mode & (stat.S_IRGRP | stat.S_IROTH):
            key = path.read_bytes()
    except OSError:
        key = None
    if key is None or len(key) < 32:
        LOG.warning(
            'compiled-code cache key %s is missing, short or not private: compiled '
            'code is rebuilt by every process',
            path,
        )
        key = secrets.token_bytes(32)
    _KEY[path] = key
    return key


def _record(data: bytes) -> str:
    return hmac.new(_key(), data, hashlib.sha256).hexdigest()


_LOADED: list[Path] = []


def _loaded_dir() -> Path:
    """A private folder for the checked copies this process loads, removed at exit."""
    if not _LOADED:
        _LOADED.append(Path(tempfile.mkdtemp(prefix='herding_ros_loaded_')))
        atexit.register(shutil.rmtree, _LOADED[0], True)
    return _LOADED[0]


def verified_copy(lib: Path) -> Path | None:
    """A private copy of ``lib`` made from the very bytes that matched its record, or None
    (missing, not private, a symlink, or bytes the record does not vouch for)."""
    record = lib.with_suffix(RECORD)
    if not (_private(lib) and _private(record) and lib.is_file()):
        return None
    try:
        data, expected = lib.read_bytes(), record.read_text().strip()
    except OSError:
        return None
    if not hmac.compare_digest(expected, _record(data)):
        return None
    fd, copy = tempfile.mkstemp(dir=_loaded_dir(), suffix=lib.suffix)
    with os.fdopen(fd, 'wb') as fh:
        fh.write(data)
    return Path(copy)


def trusted(lib: Path) -> bool:
    """A library this package built: private regular file whose record vouches for it."""
    copy = verified_copy(lib)
    if copy is None:
        return False
    copy.unlink()
    return True


def compiler() -> str | None:
    """Path of a C compiler, or None (then evaluation falls back to CasADi's VM)."""
    return shutil.which(os.environ.get('CC', 'gcc')) or shutil.which('cc')


def compile_function(fn: ca.Function, flags: tuple[str, ...] = ('-O2',)) -> ca.Function:
    """Return a compiled twin of ``fn`` (same inputs and outputs), using the cache.

    Raises RuntimeError when compilation fails; callers fall back to ``fn``.
    """
    cc = compiler()
    if cc is None:
        raise RuntimeError('no C compiler found (set CC or install gcc)')
    with tempfile.TemporaryDirectory() as tmp:
        src_name = f'{fn.name()}.c'
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            fn.generate(src_name, {'with_header': False})
        finally:
            os.chdir(cwd)
        source = Path(tmp, src_name).read_bytes()
    key = hashlib.sha256(source + ' '.join(flags).encode() + ca.__version__.encode()).hexdigest()
    out = private_cache_dir() / f'{fn.name()}_{key[:24]}.so'
    # One builder at a time per library: parallel study workers wait for the first build
    # instead of racing it (and mistaking each other's half-swapped files for planted ones).
    with open(out.with_suffix('.lock'), 'a') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        copy = verified_copy(out)
        if copy is None:
            _build(cc, flags, source, src_name, out)
            copy = verified_copy(out)
        if copy is None:  # e.g. a race with a planted file
            raise RuntimeError(f'{out} could not be verified after building it')
    return ca.external(fn.name(), str(copy))


def _build(cc: str, flags: tuple[str, ...], source: bytes, src_name: str, out: Path) -> None:
    """Compile ``source`` into ``out`` with its hash record, replacing what was there."""
    if out.exists() or out.is_symlink():
        LOG.warning('rebuilding %s: not a library this package built', out)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        src = Path(tmp, src_name)
        src.write_bytes(source)
        lib = Path(tmp, out.name)
        proc = subprocess.run(
            [cc, *flags, '-shared', '-fPIC', '-o', str(lib), str(src), '-lm'],
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            raise RuntimeError(f'compiling {out.stem} failed: {proc.stderr[-2000:]}')
        digest = Path(tmp, 'digest')
        digest.write_text(_record(lib.read_bytes()))
        os.chmod(lib, 0o700)
        os.replace(digest, out.with_suffix(RECORD))
        os.replace(lib, out)


def maybe_compile(fn: ca.Function, mode: str | bool = 'auto') -> tuple[ca.Function, bool]:
    """Compile when asked (True) or when worthwhile and possible ('auto').

    Returns (function, compiled?).  ``mode=True`` raises if compilation fails.
    """
    if mode is False or mode == 'never':
        return fn, False
    if mode == 'auto':
        if compiler() is None or fn.n_instructions() > COMPILE_MAX_INSTRUCTIONS:
            return fn, False
        try:
            return compile_function(fn), True
        except (RuntimeError, OSError) as exc:  # pragma: no cover - depends on machine
            LOG.warning('falling back to the CasADi VM: %s', exc)
            return fn, False
    return compile_function(fn), True


class BufferedFunction:
    """Evaluate a CasADi function into fixed numpy arrays without per-call allocation.

    Inputs are copied into ``self.inputs[i]`` (flat, column-major nonzeros) and
    ``__call__`` fills ``self.outputs[i]``.  The arrays are owned here, so the
    buffer pointers stay valid for the object's lifetime.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.function = fn
        self._buffer, self._trigger = fn.buffer()
        self.inputs = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, arr in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(arr))
        for i, arr in enumerate(self.outputs):
            self._buffer.set_res(i, memoryview(arr))

    def bind_input(self, i: int, array: np.ndarray) -> None:
        """Read input ``i`` from ``array`` (e.g. another function's output) without copying."""
        if (
            array.dtype != np.float64
            or array.size != self.function.nnz_in(i)
            or not array.flags.c_contiguous
        ):
            raise ValueError(
                f'input {i} needs a contiguous float64 array of {self.function.nnz_in(i)} values'
            )
        self.inputs[i] = array
        self._buffer.set_arg(i, memoryview(array))

    def __call__(self) -> list[np.ndarray]:
        """Evaluate; returns the output arrays (overwritten by the next call)."""
        self._trigger()
        return self.outputs
