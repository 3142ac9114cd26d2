"""evfleet: an electric taxi fleet simulator for lifetime revenue, battery health and grid stress."""

__version__ = "0.1.0"
