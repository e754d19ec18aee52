"""Sensor models and trajectory simulation (the paper's test motions)."""
