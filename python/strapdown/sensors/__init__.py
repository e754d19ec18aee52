"""Sensor models and trajectory simulation (the paper's test motions)."""
from .sensor_models import (SensorModel, SensorSet, ideal_sensors, paper_sensors,  # noqa: F401
                            sensors_from_noise)
from .simulator import PAPER_MAG_REF_NED, PROFILES, parse_duration, simulate  # noqa: F401
