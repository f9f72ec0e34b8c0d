"""Pictures: trajectories in the style of the paper's Fig. 3, success heatmaps.

matplotlib is imported lazily with the Agg backend, so nothing here needs a display
and importing the core never pays for matplotlib.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def plot_trajectory(scenario, traj, path: str | Path, title: str | None = None) -> Path:
    """Zones (green), pens (dashed), sheep paths (red), dog paths (blue), goal (black)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 6))
    for x, y, r in scenario.zones:
        ax.add_patch(plt.Circle((x, y), r, color='tab:green', alpha=0.35, lw=0))
    for x, y, r in scenario.pens:
        ax.add_patch(plt.Circle((x, y), r, fill=False, color='tab:green', ls='--', lw=1.5))
    for i in range(traj.sheep.shape[1]):
        ax.plot(traj.sheep[:, i, 0], traj.sheep[:, i, 1], color='tab:red', lw=1)
        ax.plot(*traj.sheep[0, i], 'o', color='tab:red', mfc='none')
        ax.plot(*traj.sheep[-1, i], 'o', color='tab:red')
    for k in range(traj.dogs.shape[1]):
        ax.plot(traj.dogs[:, k, 0], traj.dogs[:, k, 1], color='tab:blue', lw=1)
        ax.plot(*traj.dogs[0, k], 's', color='tab:blue', mfc='none')
        ax.plot(*traj.dogs[-1, k], 's', color='tab:blue')
    ax.plot(*scenario.goal, 'k*', ms=10, label='goal $x_G$')
    lo, hi, all_dogs = _view(scenario, traj)
    if not all_dogs:
        ax.text(
            0.02,
            0.02,
            'some dog positions lie outside this view',
            transform=ax.transAxes,
            fontsize=8,
            color='tab:blue',
        )
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    m = traj.metrics
    ax.set_title(
        title
        or f'{scenario.name}\nsuccess={m.get("success")}  '
        f'closest zone margin={m.get("closest_zone_margin") or 0:+.3g} m',
        fontsize=9,
    )
    ax.plot([], [], color='tab:red', label='sheep')
    ax.plot([], [], color='tab:blue', label='dogs')
    ax.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _view(scenario, traj) -> tuple[np.ndarray, np.ndarray, bool]:
    """The picture's corners, and whether every dog position is inside them.

    It frames the sheep and the zones, and the dogs only where they stay near: an
    unbounded QP can send a dog kilometres away in one tick, which would shrink the
    picture to a dot.
    """
    core = np.concatenate(
        [
            traj.sheep.reshape(-1, 2),
            np.array([z[:2] for z in scenario.zones + scenario.pens] or [scenario.goal]),
        ]
    )
    core = core[np.all(np.isfinite(core), axis=1)]
    lo, hi = core.min(axis=0) - 0.5, core.max(axis=0) + 0.5
    dogs = traj.dogs.reshape(-1, 2)
    near = dogs[np.all((dogs > lo - 2.0) & (dogs < hi + 2.0), axis=1)]
    if near.size:
        lo, hi = np.minimum(lo, near.min(axis=0) - 0.2), np.maximum(hi, near.max(axis=0) + 0.2)
    return lo, hi, len(near) == len(dogs)


def plot_heatmaps(
    panels: list[tuple[str, np.ndarray]], sheep: list[int], dogs: list[int], path: str | Path
) -> Path:
    """One success-rate heatmap (percent) per (title, grid[n_sheep, n_dogs]) panel."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4), squeeze=False)
    for ax, (title, grid) in zip(axes[0], panels):
        im = ax.imshow(grid, vmin=0, vmax=100, cmap='RdYlGn', origin='lower')
        for i in range(len(sheep)):
            for j in range(len(dogs)):
                ax.text(j, i, f'{grid[i, j]:.0f}', ha='center', va='center', fontsize=9)
        ax.set_xticks(range(len(dogs)), dogs)
        ax.set_yticks(range(len(sheep)), sheep)
        ax.set_xlabel('dogs $N_D$')
        ax.set_ylabel('sheep $N_S$')
        ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label='success %')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
