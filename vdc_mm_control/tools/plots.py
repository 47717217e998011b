"""Figures of a run in the style of the seed paper's Fig. 4-6 (PNG, matplotlib Agg)."""

from __future__ import annotations

import os
from typing import List

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402,I100 - after selecting the backend

from vdc_mm_control.tools.analysis import Series  # noqa: E402


def plot_run(series: Series, out_dir: str, title: str = '') -> List[str]:
    """Write fig4_path_3d.png, fig5_tracking_xyz.png and fig6_efforts.png; return the paths."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    d, a = series.ee_desired, series.ee_actual

    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection='3d')
    ax.plot(d[:, 0], d[:, 1], d[:, 2], 'b--', label='desired')
    ax.plot(a[:, 0], a[:, 1], a[:, 2], 'r-', lw=1, label='actual (ground truth)')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.set_title(f'End-effector path {title}')
    ax.legend()
    paths.append(os.path.join(out_dir, 'fig4_path_3d.png'))
    fig.savefig(paths[-1], dpi=110, bbox_inches='tight')
    plt.close(fig)

    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for i, name in enumerate('xyz'):
        axes[i, 0].plot(series.t, d[:, i], 'b--', label='desired')
        axes[i, 0].plot(series.t, a[:, i], 'r-', lw=1, label='actual')
        axes[i, 0].set_ylabel(f'{name} [m]')
        axes[i, 1].plot(series.t, (a[:, i] - d[:, i]) * 1e3, 'k-', lw=1)
        axes[i, 1].set_ylabel(f'error {name} [mm]')
        axes[i, 1].grid(True, alpha=0.3)
    axes[0, 0].legend()
    axes[0, 0].set_title('tracking')
    axes[0, 1].set_title('tracking error (actual - desired)')
    axes[2, 0].set_xlabel('t [s]')
    axes[2, 1].set_xlabel('t [s]')
    fig.suptitle(title)
    paths.append(os.path.join(out_dir, 'fig5_tracking_xyz.png'))
    fig.savefig(paths[-1], dpi=110, bbox_inches='tight')
    plt.close(fig)

    n = series.efforts.shape[1] if series.efforts.size else 0
    fig, axes = plt.subplots(max(n, 1), 1, figsize=(9, 1.8 * max(n, 1) + 1), sharex=True,
                             squeeze=False)
    for i in range(n):
        axes[i, 0].plot(series.effort_t, series.efforts[:, i], 'k-', lw=0.8)
        axes[i, 0].set_ylabel(f'{series.effort_names[i]}\n[N m]', fontsize=8)
        axes[i, 0].grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel('t [s]')
    fig.suptitle(f'Commanded joint efforts {title}')
    paths.append(os.path.join(out_dir, 'fig6_efforts.png'))
    fig.savefig(paths[-1], dpi=110, bbox_inches='tight')
    plt.close(fig)
    return paths
