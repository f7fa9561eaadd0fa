"""Make jiubao_measured.csv: a simulated field record of the Jiubao test vehicle, as a logger writes it.

The preset's crossing (smooth road, every mode, 1 ms), the body acceleration with white noise at
20 dB SNR (seed 7), plus 1 g (an accelerometer at rest reads gravity), in g, decimated to 200 Hz
(every 5th sample, after a 40 Hz low-pass), stamped with 6 decimals:

    PYTHONPATH=. python examples/make_measured.py     # writes examples/jiubao_measured.csv

Identify it with

    vcb identify --measured examples/jiubao_measured.csv --units g --speed 10 --spans 55,85,85,78,21.785
"""

from __future__ import annotations

import pathlib

import jax
import numpy as np
from scipy import signal

import vcb_jax as vcb
from vcb_jax import presets
from vcb_jax.roads.noise import add_signal_noise

G = 9.81  # m/s^2 per g, as the logger converts
DECIMATE = 5


def main() -> pathlib.Path:
    s = presets.jiubao()
    res = vcb.simulate(s.bridge, s.vehicle, s.dt, probes=s.probes)
    acc = np.asarray(add_signal_noise(jax.random.PRNGKey(7), res.vehicle_acc, 20.0))
    sos = signal.butter(4, 40.0, fs=1 / s.dt, output="sos")
    acc = signal.sosfiltfilt(sos, acc)[::DECIMATE]
    t = np.asarray(res.t)[::DECIMATE]
    path = pathlib.Path(__file__).resolve().parent / "jiubao_measured.csv"
    lines = ["# vertical acceleration of the test vehicle's body, Jiubao bridge northern approach",
             "# simulated (vcb_jax, preset jiubao, smooth road, 20 dB noise), 200 Hz, g, gravity included",
             "# vehicle 35 t, 11667 kN/m, damping ratio 0.2, 10 m/s; spans 55 85 85 78 21.785 m",
             "time_s,acc_z_g"]
    lines += [f"{ti:.6f},{ai:.7f}" for ti, ai in zip(t, acc / G + 1.0)]
    path.write_text("\n".join(lines) + "\n")
    return path


if __name__ == "__main__":
    print(main())
