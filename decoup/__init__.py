"""decoup: decoupling skill learning from robotic control (ICRA 2023), as a command-line pipeline."""

__version__ = "0.1.0"
