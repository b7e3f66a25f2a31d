"""Names of :mod:`lumiform.acquire`, loaded on first use (lazy_loader reads this stub)."""

from . import (
    devices,
    emulator,
    genicam_camera,
    live,
    opencv_camera,
    projector_window,
    protocols,
    pylon_camera,
    replay,
    rig,
    rig_config,
    sequencer,
    sequences,
    serial_light,
    sim_modalities,
    simulated,
)
from .capture import (
    capture,
    capture_from_rig_file,
    capture_scan,
)
from .devices import (
    Device,
    Devices,
    format_devices,
    list_devices,
)
from .live import (
    ExposureFeedback,
    exposure_feedback,
    run_live,
)
from .projector_window import (
    WindowProjector,
)
from .protocols import (
    TRIGGER_MODES,
    Camera,
    Frame,
    LightController,
    Projector,
    StrobeTiming,
    TargetStage,
)
from .replay import (
    NullLightController,
    ReplayCamera,
)
from .rig import (
    CaptureSettings,
    Rig,
    open_rig,
    simulated_rig,
)
from .rig_config import (
    CAMERA_BACKENDS,
    LIGHT_BACKENDS,
    MODALITIES,
    PROJECTOR_BACKENDS,
    RigConfig,
    load_rig,
    parse_rig,
)
from .sequencer import (
    CaptureResult,
    RoleRecord,
    capture_ps,
)
from .sequences import (
    capture_ring,
    capture_sl,
    pattern_set_meta,
)
from .serial_light import (
    SerialCommands,
    SerialLightController,
)
from .sim_modalities import (
    SimulatedFrameCamera,
    SimulatedRingScene,
    SimulatedSLProjector,
    SimulatedSLScene,
)
from .simulated import (
    Fault,
    SimulatedCamera,
    SimulatedLightController,
    SimulatedProjector,
    SimulatedScene,
    TriggerLine,
)

__all__ = [
    "CAMERA_BACKENDS",
    "LIGHT_BACKENDS",
    "MODALITIES",
    "PROJECTOR_BACKENDS",
    "TRIGGER_MODES",
    "Camera",
    "CaptureResult",
    "CaptureSettings",
    "Device",
    "Devices",
    "ExposureFeedback",
    "Fault",
    "Frame",
    "LightController",
    "NullLightController",
    "Projector",
    "ReplayCamera",
    "Rig",
    "RigConfig",
    "RoleRecord",
    "SerialCommands",
    "SerialLightController",
    "SimulatedCamera",
    "SimulatedFrameCamera",
    "SimulatedLightController",
    "SimulatedProjector",
    "SimulatedRingScene",
    "SimulatedSLProjector",
    "SimulatedSLScene",
    "SimulatedScene",
    "StrobeTiming",
    "TargetStage",
    "TriggerLine",
    "WindowProjector",
    "capture",
    "capture_from_rig_file",
    "capture_ps",
    "capture_ring",
    "capture_scan",
    "capture_sl",
    "devices",
    "emulator",
    "exposure_feedback",
    "format_devices",
    "genicam_camera",
    "list_devices",
    "live",
    "load_rig",
    "open_rig",
    "opencv_camera",
    "parse_rig",
    "pattern_set_meta",
    "projector_window",
    "protocols",
    "pylon_camera",
    "replay",
    "rig",
    "rig_config",
    "run_live",
    "sequencer",
    "sequences",
    "serial_light",
    "sim_modalities",
    "simulated",
    "simulated_rig",
]
