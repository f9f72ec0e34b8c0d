"""Abuse a study the way a long one is abused, and check that nothing is lost or changed.

    .venv/bin/python tools/study_faults.py --kills 20 --runs 50 --out /tmp/faults

1. An uninterrupted reference study (``--runs`` per cell on a 2 x 2 grid of the
   adversarial family, paper and parked controllers: 8 x runs rows).
2. The same study killed with SIGKILL at ``--kills`` moments drawn from ``--seed``
   (a number of recorded rows to wait for, so the moments do not depend on the
   machine's speed), resumed after each kill, then finished.
3. The same study on a "full disk": the process may not write past a file size
   (RLIMIT_FSIZE, the kernel's EFBIG, as a full disk's ENOSPC), then resumed without
   the limit.
4. ``--workers 1``, ``--workers 2``, ``--backend ray`` and a kill -9 + resume for every
   controller kind (``--kinds``) on a short transit study.

Prints one line per check and exits 1 if any results.csv differs from its reference
or holds a duplicate or missing run.
"""

from __future__ import annotations

import argparse
import csv
import filecmp
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from herding_ros.study.store import recorded_runs

STUDY = ['-m', 'herding_ros.study.montecarlo', '--no-progress']


def _grid(runs: int) -> list[str]:
    return [
        '--sheep',
        '2,4',
        '--dogs',
        '2',
        '--runs',
        str(runs),
        '--collision',
        'both',
        '--controller',
        'paper,parked',
        '--seed',
        '7',
    ]


def _study(args: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *STUDY, *args], capture_output=True, text=True, **kw)


def _same(path: Path, reference: Path, total: int) -> str:
    rows = list(csv.DictReader(open(path)))
    keys = [(r['controller'], r['collision'], r['n_sheep'], r['n_dogs'], r['run']) for r in rows]
    same = filecmp.cmp(path, reference, shallow=False)
    return (
        f'{"identical" if same else "DIFFERENT"}, {len(rows)} rows of {total}, '
        f'{len(keys) - len(set(keys))} duplicates'
    )


def kills(out: Path, runs: int, count: int, seed: int, reference: Path) -> bool:
    folder, total = out / 'killed', 8 * runs
    moments = sorted(np.random.default_rng(seed).integers(1, total, count).tolist())
    cmd = [sys.executable, *STUDY, *_grid(runs), '--out', str(folder)]
    resumes = 0
    for target in moments:
        argv = (
            cmd
            if not (folder / 'study.db').exists()
            else [sys.executable, *STUDY, '--resume', str(folder)]
        )
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while proc.poll() is None and recorded_runs(folder) < target:
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        resumes += 1
    done = _study(['--resume', str(folder)])
    verdict = _same(folder / 'results.csv', reference, total)
    print(
        f'kill -9 at {count} moments (after {moments} rows), {resumes + 1} resumes: '
        f'exit {done.returncode}, {verdict}'
    )
    return done.returncode == 0 and verdict.startswith('identical, ' + str(total))


def _limit(size: int):
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a signal
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))

    return apply


def full_disk(out: Path, runs: int, reference: Path) -> bool:
    folder, total = out / 'full', 8 * runs
    first = _study(_grid(runs) + ['--out', str(folder)], preexec_fn=_limit(48 * 1024))
    line = (first.stderr.strip().splitlines() or [''])[-1]
    kept = recorded_runs(folder)
    done = _study(['--resume', str(folder)])
    verdict = _same(folder / 'results.csv', reference, total)
    print(
        f'full disk (48 KB per file): exit {first.returncode} after {kept} runs '
        f'({"traceback" if "Traceback" in first.stderr else "no traceback"}: {line[:110]}); '
        f'resume exit {done.returncode}, {verdict}'
    )
    return (
        first.returncode == 1
        and 'Traceback' not in first.stderr
        and done.returncode == 0
        and verdict.startswith('identical, ' + str(total))
    )


def workers(out: Path, kinds: list[str], ray: bool) -> bool:
    ok = True
    base = [
        '--scenario',
        'transit',
        '--sheep',
        '2,3',
        '--dogs',
        '1,2',
        '--runs',
        '3',
        '--collision',
        'on',
        '--seed',
        '3',
        '--set',
        'duration=6',
        '--set',
        'dog_max_speed=1.0',
    ]
    for kind in kinds:
        folders = {}
        layouts = {'1 worker': ['--workers', '1'], '2 workers': ['--workers', '2']}
        if ray:
            layouts['ray, 2 CPUs'] = ['--workers', '2', '--backend', 'ray']
        for name, extra in layouts.items():
            folder = out / f'{kind}_{name.split(",")[0].replace(" ", "_")}'
            result = _study(base + ['--controller', kind, '--out', str(folder)] + extra)
            if result.returncode != 0:
                print(f'{kind} {name}: exit {result.returncode}: {result.stderr[-300:]}')
                ok = False
            folders[name] = folder / 'results.csv'
        # Killed after a few runs, then resumed (with another worker count).
        folder = out / f'{kind}_killed'
        proc = subprocess.Popen(
            [sys.executable, *STUDY, *base, '--controller', kind, '--out', str(folder)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        while proc.poll() is None and recorded_runs(folder) < 3:
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        _study(['--resume', str(folder), '--workers', '2'])
        folders['kill + resume'] = folder / 'results.csv'
        first = folders['1 worker']
        same = [
            name
            for name, p in folders.items()
            if p.exists() and first.exists() and filecmp.cmp(p, first, shallow=False)
        ]
        print(
            f'{kind}: identical results.csv for {", ".join(same)} ({len(same)} of {len(folders)})'
        )
        ok &= len(same) == len(folders)
    return ok


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--kills', type=int, default=20)
    p.add_argument('--runs', type=int, default=25, help='runs per cell (8 cells)')
    p.add_argument('--seed', type=int, default=0, help='draws the kill moments')
    p.add_argument('--kinds', default='paper,parked,practical,predictive')
    p.add_argument('--no-ray', action='store_true')
    p.add_argument('--out', type=Path, default=Path('/tmp/herding_study_faults'))
    args = p.parse_args(argv)
    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    whole = args.out / 'whole'
    ref = _study(_grid(args.runs) + ['--out', str(whole)])
    if ref.returncode != 0:
        print(f'reference study failed: {ref.stderr[-500:]}')
        return 1
    reference = whole / 'results.csv'
    ok = kills(args.out, args.runs, args.kills, args.seed, reference)
    ok &= full_disk(args.out, args.runs, reference)
    ok &= workers(args.out, args.kinds.split(','), not args.no_ray)
    print('all checks passed' if ok else 'SOME CHECKS FAILED')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
