"""hexftc — software-in-the-loop rig for fault-tolerant multirotor flight (command line)."""

__version__ = "0.1.0"
