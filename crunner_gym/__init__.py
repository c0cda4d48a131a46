"""crunner-gym: the DLR C-Runner SEA biped in simulation, and a Gymnasium benchmark."""

__version__ = "0.1.0"
