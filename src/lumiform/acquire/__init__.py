"""Acquisition: cameras, light controllers, projectors and the capture sequencer.

The only part of lumiform that touches devices (STYLE.md rules 1 and 12).
Hardware sits behind the small protocols of :mod:`~lumiform.acquire.protocols`;
the simulated rig (:mod:`~lumiform.acquire.simulated`) implements them and is
the default, so every capture runs on a machine with no hardware. Vendor
packages (pyserial, …) are optional extras, imported only inside their backend.

* :func:`load_rig` / :func:`open_rig`: ``rig.toml`` → devices;
* :func:`capture_ps` / :func:`capture_sl` / :func:`capture_ring` (or
  :func:`capture`, by the rig's modality) / :func:`capture_scan` /
  :func:`capture_from_rig_file`: a checked, retried sequence →
  :class:`~lumiform.types.Scan` → scan folder;
* :class:`WindowProjector`: patterns full screen on a display;
  :func:`exposure_feedback` / :func:`run_live`: the live preview;
* :func:`list_devices` / :func:`format_devices`: what is connected.
"""

from __future__ import annotations

from lumiform.acquire.capture import (
    calibration_meta,
    capture,
    capture_from_rig_file,
    capture_scan,
    with_rig_calibration,
)
from lumiform.acquire.devices import Device, Devices, format_devices, list_devices
from lumiform.acquire.live import ExposureFeedback, exposure_feedback, run_live
from lumiform.acquire.projector_window import WindowProjector
from lumiform.acquire.protocols import (
    TRIGGER_MODES,
    Camera,
    Frame,
    LightController,
    Projector,
    StrobeTiming,
    TargetStage,
)
from lumiform.acquire.replay import NullLightController, ReplayCamera
from lumiform.acquire.rig import CaptureSettings, Rig, open_rig, simulated_rig
from lumiform.acquire.rig_config import (
    CAMERA_BACKENDS,
    LIGHT_BACKENDS,
    MODALITIES,
    PROJECTOR_BACKENDS,
    RigConfig,
    load_rig,
    parse_rig,
)
from lumiform.acquire.sequencer import CaptureResult, RoleRecord, capture_ps
from lumiform.acquire.sequences import capture_ring, capture_sl, pattern_set_meta
from lumiform.acquire.serial_light import SerialCommands, SerialLightController
from lumiform.acquire.sim_modalities import (
    SimulatedFrameCamera,
    SimulatedRingScene,
    SimulatedSLProjector,
    SimulatedSLScene,
)
from lumiform.acquire.simulated import (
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
    "calibration_meta",
    "capture",
    "capture_from_rig_file",
    "capture_ps",
    "capture_ring",
    "capture_scan",
    "capture_sl",
    "exposure_feedback",
    "format_devices",
    "list_devices",
    "load_rig",
    "open_rig",
    "parse_rig",
    "pattern_set_meta",
    "run_live",
    "simulated_rig",
    "with_rig_calibration",
]
