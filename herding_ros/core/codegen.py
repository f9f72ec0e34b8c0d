"""Fast evaluation of CasADi functions: C code generation with a disk cache, buffers.

A plain ``Function`` call costs ~100 us of Python/CasADi overhead per tick.  Two
things remove it: generated C compiled once with the machine's gcc (cached on
disk by the hash of the source, so later processes load it in milliseconds), and
``Function.buffer()``, which evaluates straight into preallocated numpy arrays.
Without a compiler the same buffers run on CasADi's virtual machine.

A library is loaded into the process, so the cache is trusted only as far as it
is private: the folder must be the user's own, not a symlink, and not writable
by others (it is created 0700); each library is loaded only if it is a regular
file of the user's, not a symlink, and its SHA-256 equals the one recorded when
this package built it.  Anything else is rebuilt (or, if the folder itself is not
private, a private temporary folder is used, with a warning).
"""

from __future__ import annotations

import fcntl
import hashlib
import logging
import os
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


_PRIVATE_FALLBACK: list[Path] = []


def cache_dir() -> Path:
    """Where compiled libraries live: $HERDING_ROS_CACHE or ~/.cache/herding_ros."""
    root = os.environ.get('HERDING_ROS_CACHE') or os.path.join(
        os.path.expanduser('~'), '.cache', 'herding_ros')
    return Path(root)


def _private(path: Path) -> bool:
    """The user's own, not a symlink, writable by nobody else."""
    try:
        st = os.lstat(path)
    except OSError:
        return False
    return (not path.is_symlink() and st.st_uid == os.getuid()
            and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH))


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
        LOG.warning('compiled-code cache %s is not private (owner, symlink or permissions): '
                    'using a private temporary folder for this process', root)
        _PRIVATE_FALLBACK.append(Path(tempfile.mkdtemp(prefix='herding_ros_cache_')))
    return _PRIVATE_FALLBACK[0]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def trusted(lib: Path) -> bool:
    """A library this package built: private regular file whose hash matches its record."""
    record = lib.with_suffix('.sha256')
    if not (_private(lib) and _private(record) and lib.is_file()):
        return False
    try:
        return record.read_text().strip() == _sha256(lib)
    except OSError:
        return False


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
        if not trusted(out):
            _build(cc, flags, source, src_name, out)
    return ca.external(fn.name(), str(out))


def _build(cc: str, flags: tuple[str, ...], source: bytes, src_name: str, out: Path) -> None:
    """Compile ``source`` into ``out`` with its hash record, replacing what was there."""
    if out.exists() or out.is_symlink():
        LOG.warning('rebuilding %s: not a library this package built', out)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        src = Path(tmp, src_name)
        src.write_bytes(source)
        lib = Path(tmp, out.name)
        proc = subprocess.run([cc, *flags, '-shared', '-fPIC', '-o', str(lib), str(src), '-lm'],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f'compiling {out.stem} failed: {proc.stderr[-2000:]}')
        digest = Path(tmp, 'digest')
        digest.write_text(_sha256(lib))
        os.chmod(lib, 0o700)
        os.replace(digest, out.with_suffix('.sha256'))
        os.replace(lib, out)
    if not trusted(out):                       # e.g. a race with a planted file
        raise RuntimeError(f'{out} could not be verified after building it')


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
        if array.dtype != np.float64 or array.size != self.function.nnz_in(i) \
                or not array.flags.c_contiguous:
            raise ValueError(f'input {i} needs a contiguous float64 array of '
                             f'{self.function.nnz_in(i)} values')
        self.inputs[i] = array
        self._buffer.set_arg(i, memoryview(array))

    def __call__(self) -> list[np.ndarray]:
        """Evaluate; returns the output arrays (overwritten by the next call)."""
        self._trigger()
        return self.outputs
