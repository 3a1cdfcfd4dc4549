"""chaoperform: chaotic variations of movement pieces, performed live on servo figures."""

__version__ = "0.1.0"
