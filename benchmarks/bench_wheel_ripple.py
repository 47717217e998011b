"""
Wheel torque ripple at speed in the main job: peak-to-peak around the trend, % of the mean.

The seed scenario in the in-process batch runner (the DDS stack's run bit for bit) on the
faithful plant (actuator models, this robot's loop timing, the degraded world pose), with the
shipped controller, without its adaptation dead zone, with the MCU's plain current reading
instead of the PWM-dithered mean of 4 conversions, with the drivers' wheel velocity instead of
the observer's, and with the sensors, the world correction and the adaptation switched off one
at a time.
The wheel efforts the controller commanded (``/vdc_controller/commanded_efforts``) over the
window 19-32 s of simulated time (the platform at full speed): p2p = the peak-to-peak of
effort - its 1 s moving mean, per wheel (the larger of the two), against the mean of |effort|.
The ripple is noise-like (a peak-to-peak of about 6 standard deviations over the window), so a
single run's figure depends on the noise: every case runs with the sensor and world pose noise
seeds 0 (the main job's) to 3, and the table gives the main job's figure, the mean and the range.
Run: ``.venv/bin/python benchmarks/bench_wheel_ripple.py``.
"""

from concurrent.futures import ProcessPoolExecutor
import os
import pathlib

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from scenario_runs import machine, results_dir

from vdc_mm_control.core.actuators import default_actuator_file
from vdc_mm_control.resources import default_urdf
from vdc_mm_control.tools.batch import run_batch
import yaml

WINDOW = (19.0, 32.0)       # [s] of simulated time
MEAN_OVER = 1.0             # [s] moving mean
#: Sensor and world pose noise seeds of every case (0: the main job's).
SEEDS = (0, 1, 2, 3)
#: Marks the rows that run the actuator file with the MCU's plain current reading.
PLAIN_ADC = 'PLAIN_ADC'
CASES = {
    'shipped: quantised sensors, wheel velocity observer, world correction on': [],
    'no adaptation dead zone (adaptation_dead_zone [0, 0], wheel_adaptation_dead_zone 0)':
        ['vdc_controller.adaptation_dead_zone=[0.0, 0.0]',
         'vdc_controller.wheel_adaptation_dead_zone=0.0'],
    "the MCU's plain current reading (one conversion, no PWM dither: a dead band of one ADC "
    'step)': [PLAIN_ADC],
    "the drivers' wheel velocity (wheel_velocity_bandwidth 0)":
        ['vdc_controller.wheel_velocity_bandwidth=0.0'],
    'quantised sensors, world correction off': ['vdc_controller.world_correction=false'],
    'exact sensors (sensor_quantization false), world correction on':
        ['pybullet_sim.sensor_quantization=false'],
    'no adaptation (adaptation_enabled false)': ['vdc_controller.adaptation_enabled=false'],
    'exact sensors, world correction off, no adaptation (the floor)':
        ['pybullet_sim.sensor_quantization=false', 'vdc_controller.world_correction=false',
         'vdc_controller.adaptation_enabled=false'],
}


def plain_adc_file(out: str) -> str:
    """Write the package's actuator file with every DC motor's reading plain; return its path."""
    src = default_actuator_file(default_urdf())
    with open(src) as f:
        data = yaml.safe_load(f)
    for values in data['actuator_types'].values():
        if values.get('kind') == 'dc_motor':
            values.update(pwm_frequency=0.0, current_samples=1)
    path = os.path.join(out, 'plain_adc.actuators.yaml')
    with open(path, 'w') as f:
        yaml.safe_dump(data, f)
    return path


def wheel_efforts(bag: str):
    """Return (t [s], wheel efforts (m, 2) [N m]) from a run's bag."""
    t, e = [], []
    with AnyReader([pathlib.Path(bag)],
                   default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections
                 if c.topic == '/vdc_controller/commanded_efforts']
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            t.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            e.append(msg.effort[:2])
    return np.array(t), np.array(e)


def ripple(t: np.ndarray, effort: np.ndarray, period: float):
    """Return (p2p around the moving mean [N m], mean |effort| [N m]) in WINDOW."""
    n = max(1, int(round(MEAN_OVER / period)))
    kernel = np.ones(n) / n
    sel = (t >= WINDOW[0]) & (t <= WINDOW[1])
    p2p = 0.0
    for k in range(effort.shape[1]):
        trend = np.convolve(effort[:, k], kernel, mode='same')
        p2p = max(p2p, float(np.ptp((effort[:, k] - trend)[sel])))
    return p2p, float(np.mean(np.abs(effort[sel])))


def _one(job):
    out, index, seed, overrides = job
    run_dir = os.path.join(out, f'case{index}_seed{seed}')
    if PLAIN_ADC in overrides:
        # one file per run: two workers writing one shared file raced (a half-written file)
        os.makedirs(run_dir, exist_ok=True)
        path = plain_adc_file(run_dir)
        overrides = [o for o in overrides if o != PLAIN_ADC] + [
            f'pybullet_sim.actuator_file={path}', f'vdc_controller.actuator_file={path}']
    overrides = overrides + [f'pybullet_sim.noise_seed={seed}',
                             f'pybullet_sim.localization_seed={seed}']
    m = run_batch(run_dir, overrides, figures=False)
    t, e = wheel_efforts(os.path.join(run_dir, 'bag'))
    t = t - t[0]
    p2p, mean = ripple(t, e, m['control_period_s'])
    return index, seed, 100.0 * p2p / mean, p2p, mean, m['ee_rms_error_m']


def main() -> None:
    """Run the cases and print the table."""
    out = results_dir('wheel_ripple')
    jobs = [(out, i, seed, v) for i, v in enumerate(CASES.values()) for seed in SEEDS]
    with ProcessPoolExecutor(2) as pool:
        runs = list(pool.map(_one, jobs))
    print(f'\nWheel torque ripple, seed scenario, faithful plant (actuator models, robot loop '
          'timing, quantised sensors unless a row says otherwise, world pose 30 Hz / 1 mm / '
          '1 mrad / 30 ms), exact model, no payload, 15 ms lockstep, batch runner; window '
          f'{WINDOW[0]:.0f}-{WINDOW[1]:.0f} s after the first step, p2p around the '
          f'{MEAN_OVER:.0f} s moving mean; noise seeds {SEEDS[0]}-{SEEDS[-1]}; '
          f'{machine()}; run folders under {out}')
    print('| plant / controller | main job: p2p [N m] | mean wheel torque [N m] | p2p / mean | '
          f'p2p / mean over {len(SEEDS)} seeds: mean (min-max) | EE RMS [mm], mean |')
    print('|---|---|---|---|---|---|')
    for i, label in enumerate(CASES):
        rows = sorted((r for r in runs if r[0] == i), key=lambda r: r[1])
        main_job = rows[0]
        pct = [r[2] for r in rows]
        rms = np.mean([r[5] for r in rows]) * 1e3
        print(f'| {label} | {main_job[3]:.4f} | {main_job[4]:.4f} | {main_job[2]:.1f} % | '
              f'{np.mean(pct):.1f} % ({min(pct):.1f}-{max(pct):.1f}) | {rms:.2f} |')


if __name__ == '__main__':
    main()
