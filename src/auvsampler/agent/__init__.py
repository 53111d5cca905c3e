"""A vehicle's brain: per-cell aggregation, the decision core and the peer-exchange policy
(what each peer still lacks, acknowledgements, resends, silence); it knows no transport."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.agent.aggregation import ClosedCell
    from auvsampler.agent.core import DecisionCore
    from auvsampler.agent.core_types import CoreStats, Waypoint
    from auvsampler.agent.layer_filing import PriorShiftFiling
    from auvsampler.agent.peer_checks import PeerChecks
    from auvsampler.agent.peer_exchange import (
        PeerStatus,
        ShareAuthError,
        SharedCell,
        ShareFormatError,
        SharePacket,
        parse_sample_id,
    )
    from auvsampler.agent.plausible import PlausibleRange
    from auvsampler.agent.qc import FAIL, MISSING, NOT_EVALUATED, UNFILED_FLAGS, SampleQC
    from auvsampler.agent.sharing import (
        SHARE_PERIOD_S,
        PeerSharing,
        Received,
        ShareCodec,
        relay_after_s,
        share_period_s,
    )

__all__ = [
    "ClosedCell",
    "CoreStats",
    "DecisionCore",
    "FAIL",
    "MISSING",
    "NOT_EVALUATED",
    "PeerChecks",
    "PeerSharing",
    "PeerStatus",
    "PlausibleRange",
    "PriorShiftFiling",
    "Received",
    "SHARE_PERIOD_S",
    "SampleQC",
    "ShareAuthError",
    "ShareCodec",
    "ShareFormatError",
    "SharePacket",
    "SharedCell",
    "UNFILED_FLAGS",
    "Waypoint",
    "parse_sample_id",
    "relay_after_s",
    "share_period_s",
]

__getattr__, __dir__ = public_names(__name__, __file__)
