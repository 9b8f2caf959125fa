"""vbikit: vehicle-bridge interaction with active ISD suspensions."""
__version__ = "0.1.0"
