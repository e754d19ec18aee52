"""Calibration: geomagnetic reference field, magnetometer and gyro-bias calibration."""
