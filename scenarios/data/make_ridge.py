"""The ridge of scenarios/four_wheel_high_centre.toml: 10 cm high, 0.2 m ramps, 0.15 m flat top
from x = 1.0 m, constant across y; grid 0.02 m from (-1.0, -1.5) m.  Run from the repository root."""
import numpy as np

dx = 0.02
xs = np.arange(-1.0, 4.0 + 1e-9, dx)
ys = np.arange(-1.5, 1.5 + 1e-9, dx)
h, x0, ramp, top = 0.10, 1.0, 0.2, 0.15           # m
z = np.interp(xs, [x0, x0 + ramp, x0 + ramp + top, x0 + 2 * ramp + top], [0, h, h, 0])
np.save("scenarios/data/ridge_10cm.npy", np.repeat(z[:, None], len(ys), axis=1))
