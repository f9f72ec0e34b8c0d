"""The compiled-code cache: records keyed by a secret outside the cache, and loads of the
very bytes that were checked (no planted, truncated or swapped library is ever mapped)."""

import hashlib
import os
import subprocess

import casadi as ca
import pytest

from herding_ros.core import codegen


@pytest.fixture
def cache(tmp_path, monkeypatch):
    if codegen.compiler() is None:
        pytest.fail('this test needs a C compiler (gcc)')
    monkeypatch.setenv('HERDING_ROS_CACHE', str(tmp_path / 'cache'))
    monkeypatch.setenv('HERDING_ROS_CACHE_KEY', str(tmp_path / 'key' / 'cache.key'))
    codegen._KEY.clear()
    yield tmp_path / 'cache'
    codegen._KEY.clear()


def _twice(name: str) -> ca.Function:
    x = ca.SX.sym('x')
    return ca.Function(name, [x], [2 * x])


def _library(cache):
    libs = [p for p in cache.iterdir() if p.suffix == '.so']
    assert len(libs) == 1
    return libs[0]


def test_a_planted_library_with_a_plain_hash_record_is_rebuilt_not_run(cache, tmp_path):
    fn = _twice('planted_pair')
    codegen.compile_function(fn)
    target = _library(cache)
    marker = tmp_path / 'pwned'
    evil = tmp_path / 'evil.c'
    evil.write_text(
        '#include <stdio.h>\n__attribute__((constructor)) static void f(void)'
        f'{{ FILE *h = fopen("{marker}", "w"); if (h) fclose(h); }}\n'
        'double planted_pair(void) { return 0; }\n'
    )
    subprocess.run(
        [codegen.compiler(), '-shared', '-fPIC', '-o', str(target), str(evil)], check=True
    )
    os.chmod(target, 0o700)
    # A record an attacker can compute: the library's SHA-256 (what the cache used to keep).
    target.with_suffix(codegen.RECORD).write_text(hashlib.sha256(target.read_bytes()).hexdigest())
    compiled = codegen.compile_function(fn)
    assert float(compiled(3.0)) == 6.0
    assert not marker.exists()


def test_a_truncated_library_is_rebuilt_never_mapped(cache):
    fn = _twice('cut_short')
    codegen.compile_function(fn)
    target = _library(cache)
    whole = target.read_bytes()
    target.write_bytes(whole[: len(whole) // 3])
    assert not codegen.trusted(target)
    assert float(codegen.compile_function(fn)(2.0)) == 4.0
    assert target.read_bytes() == whole  # gcc is deterministic here


def test_what_is_loaded_is_a_copy_a_later_change_cannot_reach(cache):
    fn = _twice('copied_twin')
    compiled = codegen.compile_function(fn)
    _library(cache).write_bytes(b'\0' * 64)  # after the check: too late to matter
    assert float(compiled(5.0)) == 10.0


def test_records_of_another_key_are_not_trusted(cache, tmp_path, monkeypatch):
    fn = _twice('other_key')
    codegen.compile_function(fn)
    target = _library(cache)
    assert codegen.trusted(target)
    monkeypatch.setenv('HERDING_ROS_CACHE_KEY', str(tmp_path / 'elsewhere' / 'cache.key'))
    assert not codegen.trusted(target)


def test_a_readable_key_is_not_used(cache, caplog):
    key = codegen.cache_key_path()
    codegen.compile_function(_twice('shared_key'))
    assert codegen.trusted(_library(cache))
    key.chmod(0o644)
    codegen._KEY.clear()
    assert not codegen.trusted(_library(cache))
    assert 'not private' in caplog.text
