"""State estimation: an error-state EKF (filterpy) driven by the IMU, aided by GPS/baro/mag."""

from .ekf import EkfConfig, ErrorStateEkf

__all__ = ["EkfConfig", "ErrorStateEkf"]
