"""Ocean-model readers (SINMOD samples, CF z-level) and the TCP ocean server."""

from oceanserver.cf_zlevel import CFZLevelField
from oceanserver.field import FieldFormatError, FieldSample, OceanField
from oceanserver.readers import detect_layout, open_field
from oceanserver.sinmod import SinmodField, SinmodFormatError
from oceanserver.stencils import INTERPOLATIONS

__all__ = ["INTERPOLATIONS", "CFZLevelField", "FieldFormatError", "FieldSample", "OceanField",
           "SinmodField", "SinmodFormatError", "detect_layout", "open_field"]
