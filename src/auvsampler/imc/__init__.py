"""IMC: the vehicle link (an imcpy actor), message helpers, LSF logs, the peer codec and its
HistoricData carrier (with the same messages as light objects for in-process carriers), and
DUNE configurations; the built-in vehicle that stands in for DUNE is
:mod:`auvsampler.vehicle_sim`."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.imc.dune_config import (
        DEFAULT_BASE,
        DuneConfigError,
        dune_executable,
        find_etc_dir,
        write_dune_config,
    )
    from auvsampler.imc.followref_session import FollowRefSession, SessionPhase
    from auvsampler.imc.imc_spec import ImcSpec, ImcSpecError, installed_imc_xml, load_imc_xml
    from auvsampler.imc.link_config import DUNE_DISCOVERY_PORTS, ENTITY_DAEMON, LinkConfig
    from auvsampler.imc.log_folder import (
        DATA_LSF_GZ,
        IMC_XML_GZ,
        LOG_FOLDER_PREFIX,
        LogFolderBusy,
        compress_leftover,
        folder_imc_xml,
        message_names,
        run_log_folders,
        write_imc_xml,
    )
    from auvsampler.imc.lsf import DATA_LSF, read_lsf
    from auvsampler.imc.messages import (
        ANY_ENTITY,
        BROADCAST_ID,
        check_lat_lon,
        distance_m,
        format_entity_list,
        vehicle_imc_id,
        wants_next_reference,
    )
    from auvsampler.imc.node import LoopbackActor
    from auvsampler.imc.peer_codec import HistoricDataCodec
    from auvsampler.imc.share_mac import fleet_key
    from auvsampler.imc.share_packets import PacketCodec
    from auvsampler.imc.vehicle_link import VehicleLink

__all__ = [
    "ANY_ENTITY",
    "DUNE_DISCOVERY_PORTS",
    "ENTITY_DAEMON",
    "BROADCAST_ID",
    "DATA_LSF",
    "DATA_LSF_GZ",
    "DEFAULT_BASE",
    "DuneConfigError",
    "FollowRefSession",
    "HistoricDataCodec",
    "IMC_XML_GZ",
    "ImcSpec",
    "ImcSpecError",
    "LOG_FOLDER_PREFIX",
    "LinkConfig",
    "LogFolderBusy",
    "LoopbackActor",
    "PacketCodec",
    "SessionPhase",
    "VehicleLink",
    "compress_leftover",
    "check_lat_lon",
    "distance_m",
    "format_entity_list",
    "dune_executable",
    "find_etc_dir",
    "fleet_key",
    "folder_imc_xml",
    "installed_imc_xml",
    "load_imc_xml",
    "message_names",
    "read_lsf",
    "run_log_folders",
    "vehicle_imc_id",
    "wants_next_reference",
    "write_dune_config",
    "write_imc_xml",
]

__getattr__, __dir__ = public_names(__name__, __file__)
