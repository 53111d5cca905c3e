"""IMC: the vehicle link (an imcpy actor), message helpers, LSF logs, the peer codec and its
HistoricData carrier (with the same messages as light objects for in-process carriers), and the
built-in vehicle (FollowReference and kinematics)."""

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
    from auvsampler.imc.kinematics import VehicleLimits
    from auvsampler.imc.link_config import LinkConfig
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
    from auvsampler.imc.messages import ANY_ENTITY, BROADCAST_ID, distance_m, wants_next_reference
    from auvsampler.imc.node import LoopbackActor
    from auvsampler.imc.peer_codec import HistoricDataCodec
    from auvsampler.imc.share_mac import fleet_key
    from auvsampler.imc.share_packets import PacketCodec
    from auvsampler.imc.vehicle_link import VehicleLink
    from auvsampler.imc.vehicle_sim import DUNE_DEFAULT_POSITION_DEG, VehicleSim, VehicleSimConfig

__all__ = [
    "ANY_ENTITY",
    "BROADCAST_ID",
    "DATA_LSF",
    "DATA_LSF_GZ",
    "DEFAULT_BASE",
    "DUNE_DEFAULT_POSITION_DEG",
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
    "VehicleLimits",
    "VehicleLink",
    "VehicleSim",
    "VehicleSimConfig",
    "compress_leftover",
    "distance_m",
    "dune_executable",
    "find_etc_dir",
    "fleet_key",
    "folder_imc_xml",
    "installed_imc_xml",
    "load_imc_xml",
    "message_names",
    "read_lsf",
    "run_log_folders",
    "wants_next_reference",
    "write_dune_config",
    "write_imc_xml",
]

__getattr__, __dir__ = public_names(__name__, __file__)
