"""SINMOD ocean-model reader and the TCP ocean server."""

from oceanserver.sinmod import FieldSample, SinmodField, SinmodFormatError

__all__ = ["FieldSample", "SinmodField", "SinmodFormatError"]
