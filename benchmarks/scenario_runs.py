"""The benchmarks' shared helpers: the main job as a subprocess, results folders, the machine."""

import json
import os
import subprocess
import sys
import time
from typing import Dict, Sequence

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(results: str, name: str, overrides: Sequence[str] = (), extra: Sequence[str] = ()
        ) -> Dict[str, object]:
    """Run one scenario into ``results/name`` and return metrics.json (raises on failure)."""
    cmd = [sys.executable, '-m', 'vdc_mm_control.tools.run_scenario', '--results', results,
           '--name', name, *extra]
    for item in overrides:
        cmd += ['--set', item]
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f'{name} failed:\n{proc.stdout}\n{proc.stderr}')
    with open(os.path.join(results, name, 'metrics.json')) as f:
        metrics = json.load(f)
    metrics['benchmark_wall_s'] = time.monotonic() - t0
    return metrics


def machine() -> str:
    """Return ``'N cores, load average L'`` of this machine now (printed with every timing)."""
    return f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}'


def results_dir(label: str) -> str:
    """Return a fresh results folder for a benchmark under results/benchmarks/."""
    path = os.path.join(REPO, 'results', 'benchmarks', f"{label}_{time.strftime('%Y%m%d_%H%M%S')}")
    os.makedirs(path, exist_ok=True)
    return path
