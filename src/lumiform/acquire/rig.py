"""Opening a rig: the devices, simulated scene and capture settings a rig file names.

:func:`open_rig` builds the devices of a checked rig file
(:func:`lumiform.acquire.rig_config.load_rig`) — camera, light controller,
projector, simulated scene — into a :class:`Rig`, opening hardware backends
only when named; :func:`simulated_rig` is the default simulated station.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lumiform.acquire.genicam_camera import GenICamCamera
from lumiform.acquire.opencv_camera import OpenCVCamera
from lumiform.acquire.protocols import (
    Camera,
    LightController,
    Projector,
    StrobeTiming,
    TargetStage,
)
from lumiform.acquire.pylon_camera import PylonCamera
from lumiform.acquire.replay import NullLightController, ReplayCamera
from lumiform.acquire.rig_config import (
    _CALIBRATIONS,
    SIM_RING_GAINS,
    RigConfig,
)
from lumiform.acquire.serial_light import SerialCommands, SerialLightController
from lumiform.acquire.simulated import (
    Fault,
    SimulatedCamera,
    SimulatedLightController,
    SimulatedProjector,
    SimulatedScene,
    TriggerLine,
)
from lumiform.errors import InputError
from lumiform.sim import Material, OrthographicCamera, PhotometricRig, RingLight
from lumiform.structured.patterns import PatternSet

__all__ = ["CaptureSettings", "Rig", "open_rig", "simulated_rig"]


_SEGMENT_ORDER = "counter-clockwise from +x (right, up, left, down)"


@dataclass(frozen=True)
class CaptureSettings:
    """Checks and retries of the capture sequencer.

    Parameters
    ----------
    timeout_ms : float
        How long to wait for each frame (after the previous one).
    retries : int
        Extra attempts of a whole light sequence after a faulty one.
    dark_level : float
        A frame is dark when fewer than `min_lit_fraction` of its pixels
        exceed this fraction of full scale.
    min_lit_fraction : float
        See `dark_level`.
    saturation_fraction : float
        A frame is saturated when more than this fraction of its pixels are
        at full scale.
    calibration : {"chrome_sphere", "none"}
        Capture the chrome sphere under the same sequence after the part.
    """

    timeout_ms: float = 1000.0
    retries: int = 2
    dark_level: float = 0.02
    min_lit_fraction: float = 0.01
    saturation_fraction: float = 0.01
    calibration: str = "chrome_sphere"

    def __post_init__(self) -> None:
        if not self.timeout_ms > 0:
            raise InputError(f"`capture.timeout_ms` must be > 0; got {self.timeout_ms!r}.")
        if int(self.retries) != self.retries or self.retries < 0:
            raise InputError(f"`capture.retries` must be an integer >= 0; got {self.retries!r}.")
        for name in ("dark_level", "min_lit_fraction", "saturation_fraction"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise InputError(f"`capture.{name}` must be in [0, 1]; got {value!r}.")
        if self.calibration not in _CALIBRATIONS:
            raise InputError(
                f"`capture.calibration` must be one of {list(_CALIBRATIONS)}; "
                f"got {self.calibration!r}."
            )

    def as_dict(self) -> dict[str, Any]:
        """All settings by name."""
        return {
            "timeout_ms": float(self.timeout_ms),
            "retries": int(self.retries),
            "dark_level": float(self.dark_level),
            "min_lit_fraction": float(self.min_lit_fraction),
            "saturation_fraction": float(self.saturation_fraction),
            "calibration": self.calibration,
        }


@dataclass
class Rig:
    """Backends ready to open, and the rig metadata a scan records.

    Attributes
    ----------
    camera, light : Camera, LightController
        The devices (not yet open; ``with rig:`` opens both).
    stage : TargetStage or None
        Swaps part and calibration target (the simulated scene, a replay);
        None on a real rig, where the operator does it.
    lights_meta : dict
        The ``[lights]`` table of the scan (ring geometry, segment order).
    camera_meta : dict
        Keys merged over ``camera.describe()`` (``pixel_size_mm`` of a real rig).
    extra_meta : dict
        Further tables (``part``, ``simulation`` for the simulated rig).
    settings : CaptureSettings
        Checks and retries.
    sphere_radius_mm : float
        Radius of the chrome sphere (the ``calibration`` table).
    name : str
        From ``[rig] name``.
    source : str or None
        The rig file.
    modality : {"photometric_stereo", "structured_light", "color_ring"}
        Which capture sequence the rig runs (``[rig] modality``).
    projector : Projector or None
        The pattern projector (structured light).
    patterns : PatternSet or None
        The patterns it shows, in order (structured light; ``[patterns]``);
        None until the projector is open when its resolution comes from the
        display.
    pattern_options : dict
        ``make_patterns`` options of ``[patterns]`` (used when `patterns` is None).
    """

    camera: Camera
    light: LightController
    stage: TargetStage | None = None
    lights_meta: dict[str, Any] = field(default_factory=dict)
    camera_meta: dict[str, Any] = field(default_factory=dict)
    extra_meta: dict[str, Any] = field(default_factory=dict)
    settings: CaptureSettings = field(default_factory=CaptureSettings)
    sphere_radius_mm: float = 12.5
    name: str = ""
    source: str | None = None
    modality: str = "photometric_stereo"
    projector: Projector | None = None
    patterns: PatternSet | None = None
    pattern_options: dict[str, Any] = field(default_factory=dict)

    def __enter__(self) -> Rig:
        self.camera.open()
        try:
            self.light.open()
            if self.projector is not None:
                try:
                    self.projector.open()
                except BaseException:
                    self.light.close()
                    raise
        except BaseException:
            self.camera.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            if self.projector is not None:
                self.projector.close()
        finally:
            try:
                self.light.close()
            finally:
                self.camera.close()


# --------------------------------------------------------------------------- building


def _timing(light: Mapping[str, Any], defaults: StrobeTiming) -> StrobeTiming:
    return StrobeTiming(
        delay_us=light.get("delay_us", defaults.delay_us),
        trigger_width_us=light.get("trigger_width_us", defaults.trigger_width_us),
        strobe_width_us=light.get("strobe_width_us", defaults.strobe_width_us),
        frame_period_us=light.get("frame_period_us", defaults.frame_period_us),
    )


def _settings(capture: Mapping[str, Any]) -> CaptureSettings:
    keys = CaptureSettings().as_dict()
    return CaptureSettings(**{k: v for k, v in capture.items() if k in keys})


def _photometric_rig(
    camera: Mapping[str, Any], light: Mapping[str, Any], scene: Mapping[str, Any]
):
    base = PhotometricRig()
    cam, ring = base.camera, base.ring
    size = camera.get("pixel_size_mm", list(cam.pixel_size_mm))
    if len(size) != 2:
        raise InputError(f"`camera.pixel_size_mm` must be [dx, dy] in mm; got {size!r}.")
    return PhotometricRig(
        camera=OrthographicCamera(
            camera.get("width_px", cam.width_px),
            camera.get("height_px", cam.height_px),
            (float(size[0]), float(size[1])),
            bit_depth=camera.get("bit_depth", cam.bit_depth),
            full_well_e=camera.get("full_well_e", cam.full_well_e),
            read_noise_e=camera.get("read_noise_e", cam.read_noise_e),
            noise=camera.get("noise", cam.noise),
        ),
        ring=RingLight(
            inner_diameter_mm=light.get("inner_diameter_mm", ring.inner_diameter_mm),
            outer_diameter_mm=light.get("outer_diameter_mm", ring.outer_diameter_mm),
            working_distance_mm=light.get("working_distance_mm", ring.working_distance_mm),
            n_segments=light.get("n_segments", ring.n_segments),
            emitters_per_segment=ring.emitters_per_segment,
            radial_rows=ring.radial_rows,
            mode=light.get("mode", ring.mode),
        ),
        part_material=Material(
            albedo=scene.get("part_albedo", base.part_material.albedo),
            specular=base.part_material.specular,
            shininess=base.part_material.shininess,
        ),
        base_material=Material(
            albedo=scene.get("base_albedo", base.base_material.albedo),
            specular=base.base_material.specular,
            shininess=base.base_material.shininess,
        ),
        exposure=scene.get("exposure", base.exposure),
        sphere_radius_mm=scene.get("sphere_radius_mm", base.sphere_radius_mm),
        shadows=scene.get("shadows", base.shadows),
        supersample=scene.get("supersample", base.supersample),
    )


def _ring_meta(ring: RingLight, *, simulated: bool, model: str | None) -> dict[str, Any]:
    meta: dict[str, Any] = {
        "kind": "segmented_ring",
        "model": model or ("SL-120W (simulated)" if simulated else "SL-120W"),
        "inner_diameter_mm": ring.inner_diameter_mm,
        "outer_diameter_mm": ring.outer_diameter_mm,
        "working_distance_mm": ring.working_distance_mm,
        "n_segments": ring.n_segments,
        "segment_order": _SEGMENT_ORDER,
    }
    if simulated:
        meta["model_mode"] = ring.mode
    return meta


def simulated_rig(
    part: str = "pyramid-50",
    *,
    rig: PhotometricRig | None = None,
    seed: int = 0,
    faults: tuple[Fault, ...] | list[Fault] = (),
    timing: StrobeTiming | None = None,
    settings: CaptureSettings | None = None,
    exposure_us: float = 10_000.0,
) -> Rig:
    """The simulated rig: camera and controller on one trigger line, scene as stage.

    With the same `part`, `rig` and `seed`, :func:`lumiform.acquire.capture_ps`
    on this rig gives the images of :func:`lumiform.sim.simulate_ps_scan`.

    Examples
    --------
    >>> r = simulated_rig("cube-20")
    >>> r.camera.name, r.light.name, r.lights_meta["n_segments"]
    ('simulated', 'simulated', 4)
    """
    scene = SimulatedScene(part, rig=rig, seed=seed, faults=faults)
    line = TriggerLine()
    camera = SimulatedCamera(scene, line=line, exposure_us=exposure_us)
    light = SimulatedLightController(scene, line, timing=timing)
    return Rig(
        camera=camera,
        light=light,
        stage=scene,
        lights_meta=_ring_meta(scene.rig.ring, simulated=True, model=None),
        extra_meta=scene.describe(),
        settings=settings or CaptureSettings(),
        sphere_radius_mm=scene.rig.sphere_radius_mm,
        name="simulated",
    )


def _device_camera(cam: Mapping[str, Any], base_dir: str, settings: Mapping[str, Any]) -> Camera:
    """The opencv, genicam or pylon camera of a ``[camera]`` table (not opened)."""
    backend = cam["backend"]
    extra = {
        k: cam[k]
        for k in ("trigger_source", "trigger_activation", "num_buffers", "serial_number")
        if k in cam
    }
    if backend == "opencv":
        source: int | str = cam.get("index", 0)
        if "source" in cam:
            text = cam["source"]
            is_local = not re.match(r"^[a-z][a-z0-9+.-]*://", text, re.IGNORECASE)
            if is_local and not text.startswith("/dev/") and not Path(text).is_absolute():
                text = str(Path(base_dir) / text)
            source = text
        options = {
            k: cam[k]
            for k in ("api", "width_px", "height_px", "fps", "frame_period_s")
            if k in cam
        }
        return OpenCVCamera(source, **options, **settings)
    if backend == "genicam":
        cti = cam.get("cti")
        if cti is not None and cti != "simulated" and not Path(cti).is_absolute():
            cti = str(Path(base_dir) / cti)
        return GenICamCamera(
            cti,
            device_id=cam.get("device_id"),
            index=cam.get("index", 0),
            **extra,
            **settings,
        )
    return PylonCamera(**extra, **settings)


def open_rig(config: RigConfig, *, faults: tuple[Fault, ...] | list[Fault] = ()) -> Rig:
    """Build the backends a :class:`RigConfig` names (not opened yet).

    Parameters
    ----------
    config : RigConfig
        From :func:`~lumiform.acquire.rig_config.load_rig` or
        :func:`~lumiform.acquire.rig_config.parse_rig`.
    faults : sequence of Fault
        Faults for a simulated scene (tests).

    Returns
    -------
    Rig
    """
    if config.rig.get("modality", "photometric_stereo") != "photometric_stereo":
        return _open_projection_or_ring(config, faults)
    cam, lt, scene_cfg, cap = config.camera, config.light, config.scene, config.capture
    settings = _settings(cap)
    timing = _timing(lt, StrobeTiming())
    camera_settings: dict[str, Any] = {
        k: cam[k] for k in ("exposure_us", "gain_db", "pixel_format", "trigger_mode") if k in cam
    }
    ring_defaults = RingLight()
    stage: TargetStage | None = None
    extra: dict[str, Any] = {}
    camera_meta: dict[str, Any] = {}
    camera: Camera
    if cam["backend"] == "simulated":
        prig = _photometric_rig(cam, lt, scene_cfg)
        scene = SimulatedScene(
            scene_cfg.get("part", "pyramid-50"),
            rig=prig,
            seed=scene_cfg.get("seed", 0),
            faults=faults,
        )
        line = TriggerLine()
        camera = SimulatedCamera(scene, line=line, **camera_settings)
        stage, extra = scene, scene.describe()
        ring = prig.ring
        sphere = prig.sphere_radius_mm
        simulated = True
    elif cam["backend"] in ("opencv", "genicam", "pylon"):
        camera = _device_camera(cam, config.base_dir, camera_settings)
        ring = RingLight(
            inner_diameter_mm=lt.get("inner_diameter_mm", ring_defaults.inner_diameter_mm),
            outer_diameter_mm=lt.get("outer_diameter_mm", ring_defaults.outer_diameter_mm),
            working_distance_mm=lt.get("working_distance_mm", ring_defaults.working_distance_mm),
            n_segments=lt.get("n_segments", ring_defaults.n_segments),
        )
        sphere = cap.get("sphere_radius_mm", 12.5)
        simulated = False
        for key in ("model", "pixel_size_mm"):
            if key in cam:
                camera_meta[key] = cam[key]
    else:
        folder = Path(cam["folder"])
        if not folder.is_absolute():
            folder = Path(config.base_dir) / folder
        replay = ReplayCamera(
            folder,
            frame_period_s=cam.get("frame_period_s", 0.05),
            pixel_size_mm=cam.get("pixel_size_mm"),
            bit_depth=cam.get("bit_depth"),
            **camera_settings,
        )
        camera, stage = replay, replay
        ring = RingLight(
            inner_diameter_mm=lt.get("inner_diameter_mm", ring_defaults.inner_diameter_mm),
            outer_diameter_mm=lt.get("outer_diameter_mm", ring_defaults.outer_diameter_mm),
            working_distance_mm=lt.get("working_distance_mm", ring_defaults.working_distance_mm),
            n_segments=lt.get("n_segments", ring_defaults.n_segments),
        )
        sphere = cap.get("sphere_radius_mm", 12.5)
        simulated = False
        if "model" in cam:
            camera_meta["model"] = cam["model"]
    if "sphere_radius_mm" in cap and simulated:
        raise InputError(
            f"{config.source}: `capture.sphere_radius_mm` is set by `scene.sphere_radius_mm` "
            "on the simulated rig (the simulator renders that sphere); move it there."
        )
    light: LightController
    n = ring.n_segments
    if lt["backend"] == "simulated":
        if not isinstance(camera, SimulatedCamera):  # parse_rig rejects this already
            raise InputError("light backend 'simulated' needs camera backend 'simulated'.")
        light = SimulatedLightController(
            camera.scene, camera.line, timing=timing, intensities=lt.get("intensities")
        )
    elif lt["backend"] == "serial":
        light = SerialLightController(
            lt["port"],
            baudrate=lt.get("baudrate", 115_200),
            timeout_ms=lt.get("timeout_ms", 500.0),
            commands=SerialCommands(**lt.get("commands", {})),
            n_channels=n,
            intensities=lt.get("intensities"),
            timing=timing,
            command_retries=lt.get("command_retries", 2),
            exclusive=lt.get("exclusive", True),
        )
    else:
        light = NullLightController(n, timing=timing)
    if "sequence" in lt:
        light.set_sequence(lt["sequence"])
    lights_meta = _ring_meta(ring, simulated=simulated, model=lt.get("model"))
    if "directions" in lt:
        lights_meta["directions"] = lt["directions"]
    return Rig(
        camera=camera,
        light=light,
        stage=stage,
        lights_meta=lights_meta,
        camera_meta=camera_meta,
        extra_meta=extra,
        settings=settings,
        sphere_radius_mm=float(sphere),
        name=str(config.rig.get("name", "")),
        source=config.source,
    )


def _sim_camera(cam: Mapping[str, Any], defaults: OrthographicCamera) -> OrthographicCamera:
    size = cam.get("pixel_size_mm", list(defaults.pixel_size_mm))
    if len(size) != 2:
        raise InputError(f"`camera.pixel_size_mm` must be [dx, dy] in mm; got {size!r}.")
    return OrthographicCamera(
        cam.get("width_px", defaults.width_px),
        cam.get("height_px", defaults.height_px),
        (float(size[0]), float(size[1])),
        bit_depth=cam.get("bit_depth", defaults.bit_depth),
        full_well_e=cam.get("full_well_e", defaults.full_well_e),
        read_noise_e=cam.get("read_noise_e", defaults.read_noise_e),
        noise=cam.get("noise", defaults.noise),
    )


def _projector(
    table: Mapping[str, Any], scene: Any | None, patterns_shape: tuple[int, int] | None
) -> Projector:
    timing = {k: table[k] for k in ("refresh_hz", "settle_frames", "latency_ms") if k in table}
    size = {k: table[k] for k in ("width_px", "height_px") if k in table}
    if table["backend"] == "window":
        from lumiform.acquire.projector_window import WindowProjector

        return WindowProjector(
            display=table.get("display"), monitor=table.get("monitor", 0), **size, **timing
        )
    if scene is not None:
        from lumiform.acquire.sim_modalities import SimulatedSLProjector

        return SimulatedSLProjector(scene, **timing)
    if patterns_shape is not None:
        size.setdefault("height_px", patterns_shape[0])
        size.setdefault("width_px", patterns_shape[1])
    return SimulatedProjector(**size, **timing)


def _open_projection_or_ring(config: RigConfig, faults: tuple[Fault, ...] | list[Fault]) -> Rig:
    """The structured-light or colour-ring rig of a :class:`RigConfig`."""
    from lumiform.acquire.sim_modalities import (
        SimulatedFrameCamera,
        SimulatedRingScene,
        SimulatedSLScene,
    )
    from lumiform.structured import make_patterns

    modality = config.rig["modality"]
    cam, scene_cfg = config.camera, config.scene
    settings = _settings(config.capture)
    camera_settings: dict[str, Any] = {
        k: cam[k] for k in ("exposure_us", "gain_db", "pixel_format", "trigger_mode") if k in cam
    }
    camera_settings.setdefault("trigger_mode", "software")
    part = scene_cfg.get("part", "pyramid-20" if modality == "structured_light" else "sphere-cap")
    seed = scene_cfg.get("seed", 0)
    camera: Camera
    stage: TargetStage | None = None
    projector: Projector | None = None
    patterns = None
    extra: dict[str, Any] = {}
    camera_meta: dict[str, Any] = {}
    lights_meta: dict[str, Any] = {}
    simulated = cam["backend"] == "simulated"
    if modality == "structured_light":
        proj = config.projector
        if simulated or "width_px" in proj or "height_px" in proj:
            width = proj.get("width_px", 1024)
            height = proj.get("height_px", 768)
            patterns = make_patterns(width, height, **_pattern_options(config.patterns))
    if simulated:
        if modality == "structured_light":
            if patterns is None:  # pragma: no cover - made above for the simulated camera
                raise InputError("the simulated structured-light rig needs a pattern set.")
            sensor = _sim_camera(cam, OrthographicCamera(256, 192, (0.2, 0.2), bit_depth=12))
            sl_scene = SimulatedSLScene(
                part,
                patterns,
                camera=sensor,
                options=config.sl,
                albedo=scene_cfg.get("albedo", 1.0),
                seed=seed,
                faults=faults,
            )
            projector = _projector(config.projector, sl_scene, None)
            camera = SimulatedFrameCamera(sl_scene, **camera_settings)
            stage = sl_scene
        else:
            sensor = _sim_camera(cam, OrthographicCamera(120, 90, (0.2, 0.2), bit_depth=8))
            # ring powers that put every channel near 80 % of full scale on the demo parts
            # (the renderer's default gains of 1 saturate the red channel on the base)
            options = {"gains": list(SIM_RING_GAINS), **config.ring}
            ring_scene = SimulatedRingScene(
                part, camera=sensor, options=options, seed=seed, faults=faults
            )
            camera = SimulatedFrameCamera(ring_scene, **camera_settings)
            stage = ring_scene
    else:
        if cam["backend"] == "replay":
            folder = Path(cam["folder"])
            if not folder.is_absolute():
                folder = Path(config.base_dir) / folder
            replay = ReplayCamera(
                folder,
                frame_period_s=cam.get("frame_period_s", 0.05),
                pixel_size_mm=cam.get("pixel_size_mm"),
                bit_depth=cam.get("bit_depth"),
                **camera_settings,
            )
            camera, stage = replay, replay
            if "model" in cam:
                camera_meta["model"] = cam["model"]
        else:
            camera = _device_camera(cam, config.base_dir, camera_settings)
            for key in ("model", "pixel_size_mm"):
                if key in cam:
                    camera_meta[key] = cam[key]
        if modality == "structured_light":
            shape = None if patterns is None else patterns.shape
            projector = _projector(config.projector, None, shape)
        else:
            lights_meta = {"kind": "color_ring", **config.ring}
    return Rig(
        camera=camera,
        light=NullLightController(),
        stage=stage,
        lights_meta=lights_meta,
        camera_meta=camera_meta,
        extra_meta=extra,
        settings=settings,
        name=str(config.rig.get("name", "")),
        source=config.source,
        modality=modality,
        projector=projector,
        patterns=patterns,
        pattern_options=_pattern_options(config.patterns),
    )


def _pattern_options(table: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(table)
    if "periods_px" in out:
        out["periods_px"] = tuple(float(v) for v in out["periods_px"])
    return out
