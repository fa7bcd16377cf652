"""gctl: experiment control for measuring G by atom interferometry."""

__version__ = "0.1.0"
