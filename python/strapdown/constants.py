"""Physical constants and defaults used across the package (one place each)."""
import numpy as np

G0 = 9.80665
"""Standard gravity, m/s^2: the "g" of accelerometer datasheets and the simulator's |g|."""

DEFAULT_MAG_REF_NED_UT = np.array([20.0, 0.0, 45.0])
"""A mid-latitude field (north, east, down, uT): the board's built-in default and the
reference used when a log says nothing about its place. Not a substitute for the real
field (`strapdown field`)."""
