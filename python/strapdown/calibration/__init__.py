"""Calibration: geomagnetic reference field, magnetometer, accelerometer, gyro bias and the
gyro's sensitivity/cross-axis matrix."""
