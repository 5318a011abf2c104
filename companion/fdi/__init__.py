"""Motor-failure detection and isolation (model-based residual, GLR bank per motor)."""

from .detector import Detection, DetectorConfig, FailureDetector, MotorModel, commands_to_rpm

__all__ = ["Detection", "DetectorConfig", "FailureDetector", "MotorModel", "commands_to_rpm"]
