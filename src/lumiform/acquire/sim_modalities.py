"""Simulated structured-light and colour-ring rigs (projector, cameras, scenes).

The structured-light pair: :class:`SimulatedSLProjector` shows the patterns of
a :class:`~lumiform.structured.PatternSet` and tells the scene which one is on
screen; :class:`SimulatedFrameCamera` then delivers the frame the simulator
rendered for that pattern. The colour-ring camera delivers the one colour
image of :func:`lumiform.sim.render_color_ring`.

The simulator is called in exactly two places, :func:`simulate_sl_frames`
(:func:`lumiform.sim.structured.render_structured`) and
:func:`simulate_ring_frame` (:func:`lumiform.sim.colorring.render_color_ring`),
each once per scene: the whole pattern stack is rendered with one generator,
as the simulator does, so a capture is bit-identical to the direct simulation
with the same settings, also after a retried sequence.

Faults (:class:`~lumiform.acquire.simulated.Fault`, ``segment`` = pattern
index): ``"show_fails"`` (the projector raises), ``"stale_frame"`` (the camera
delivers the previous pattern's frame: the projector had not switched yet),
``"no_frame"`` (camera timeout), ``"late"``, ``"duplicate_counter"``,
``"dark"``, ``"saturated"``.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from lumiform._checks import check_choice
from lumiform.acquire.protocols import Frame
from lumiform.acquire.simulated import (
    Fault,
    SimulatedCameraBase,
    SimulatedProjector,
)
from lumiform.errors import DeviceError, InputError
from lumiform.sim import OrthographicCamera, get_part
from lumiform.structured.patterns import PatternSet

__all__ = [
    "SimulatedFrameCamera",
    "SimulatedRingScene",
    "SimulatedSLProjector",
    "SimulatedSLScene",
    "ring_option_types",
    "simulate_ring_frame",
    "simulate_sl_frames",
    "sl_option_types",
]

_PIXEL_FORMATS = {
    1: {8: ("Mono8",), 12: ("Mono12", "Mono16"), 16: ("Mono16",)},
    3: {8: ("RGB8",), 12: ("RGB12", "RGB16"), 16: ("RGB16",)},
}


# --------------------------------------------------------------------------- the adapters


def simulate_sl_frames(
    part: str,
    patterns: PatternSet,
    *,
    camera: OrthographicCamera,
    options: Mapping[str, Any],
    albedo: float,
    seed: int,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Render one frame per pattern: the one call into the SL simulator.

    Parameters
    ----------
    part : str
        Name in :data:`lumiform.sim.PARTS`.
    patterns : PatternSet
        What the projector shows.
    camera : OrthographicCamera
        Sensor and pixel grid.
    options : mapping
        Further fields of :class:`lumiform.sim.StructuredLightRig` (rig.toml
        ``[sl]``; :func:`sl_option_types` lists them).
    albedo : float
        Lambertian albedo of the part.
    seed : int
        Seed of the camera noise.

    Returns
    -------
    frames : numpy.ndarray, shape (N, H, W)
        ``render_structured(part, patterns, rig, albedo=albedo, seed=seed).captures``.
    rig_meta : dict
        The rig's fields other than the camera (for ``scan.toml``).
    """
    from lumiform.sim.structured import StructuredLightRig, render_structured

    rig = StructuredLightRig(camera=camera, **options)
    frames = render_structured(part, patterns, rig, albedo=albedo, seed=seed).captures
    meta = {f.name: getattr(rig, f.name) for f in dataclasses.fields(rig) if f.name != "camera"}
    return frames, meta


def sl_option_types() -> dict[str, type]:
    """Keys of rig.toml ``[sl]``: the simulator rig's scalar fields and their types."""
    from lumiform.sim.structured import StructuredLightRig

    return _scalar_fields(StructuredLightRig, exclude=("camera",))


def simulate_ring_frame(
    part: str, *, camera: OrthographicCamera, options: Mapping[str, Any], seed: int
) -> tuple[np.ndarray, dict[str, Any]]:
    """Render the colour image: the one call into the colour-ring simulator.

    Parameters
    ----------
    part : str
        Name in :data:`lumiform.sim.PARTS`.
    camera : OrthographicCamera
        Sensor and pixel grid (resolution, pixel size, bit depth, noise).
    options : mapping
        rig.toml ``[ring]``: fields of :class:`lumiform.colorring.ColorRingRig`,
        ``emitters_per_ring`` and ``crosstalk`` (``"3ccd"``, ``"bayer"`` or a
        3×3 matrix).
    seed : int
        Seed of the camera noise.

    Returns
    -------
    image : numpy.ndarray, shape (H, W, 3)
        ``render_color_ring(part, light=…, shape=…, pixel_size_mm=…, crosstalk=…,
        camera=camera, seed=seed)[0]``.
    ring_meta : dict
        Ring geometry, gains, emitters and crosstalk (for ``scan.toml``).
    """
    from lumiform.colorring.model import ColorRingRig
    from lumiform.sim.colorring import BAYER_CROSSTALK, ColorRingLight, render_color_ring

    opts = dict(options)
    emitters = int(opts.pop("emitters_per_ring", 72))
    crosstalk_opt = opts.pop("crosstalk", "3ccd")
    if crosstalk_opt == "3ccd":
        crosstalk: Any = None
    elif crosstalk_opt == "bayer":
        crosstalk = BAYER_CROSSTALK
    elif isinstance(crosstalk_opt, str):
        raise InputError(
            f"`ring.crosstalk` must be '3ccd', 'bayer' or a 3x3 matrix; got {crosstalk_opt!r}."
        )
    else:
        crosstalk = crosstalk_opt
    values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in opts.items()}
    geometry = ColorRingRig(**values)
    light = ColorRingLight(rig=geometry, emitters_per_ring=emitters)
    image, _ = render_color_ring(
        part,
        light=light,
        shape=camera.shape,
        pixel_size_mm=camera.pixel_size_mm,
        crosstalk=crosstalk,
        camera=camera,
        seed=seed,
    )
    meta: dict[str, Any] = {
        "kind": "color_ring",
        **{f.name: getattr(geometry, f.name) for f in dataclasses.fields(geometry)},
        "emitters_per_ring": emitters,
        "crosstalk": crosstalk_opt if isinstance(crosstalk_opt, str) else crosstalk,
    }
    return image, meta


def ring_option_types() -> dict[str, type]:
    """Keys of rig.toml ``[ring]`` and their types."""
    from lumiform.colorring.model import ColorRingRig

    return {**_scalar_fields(ColorRingRig), "emitters_per_ring": int, "crosstalk": object}


def _scalar_fields(cls: type, exclude: Iterable[str] = ()) -> dict[str, type]:
    out: dict[str, type] = {}
    for f in dataclasses.fields(cls):
        if f.name in exclude:
            continue
        default = f.default
        if default is dataclasses.MISSING and f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        out[f.name] = list if isinstance(default, tuple) else type(default)
    return out


# --------------------------------------------------------------------------- scenes


class _Scene:
    """Attempt counting and fault lookup shared by the SL and ring scenes."""

    def __init__(self, part: str, seed: int, faults: Iterable[Fault]) -> None:
        self.part = get_part(part)
        self.part_name = part
        self.seed = int(seed)
        self.faults = tuple(faults)
        self.role = "part"
        self.attempts: dict[str, int] = {}
        self.shown = 0
        self._lock = threading.Lock()
        self._frames: np.ndarray | None = None
        self.sim_meta: dict[str, Any] = {}

    def present(self, role: str) -> None:
        """Only the part can be put under this camera."""
        self.role = check_choice(role, ("part",), "role")

    def begin_sequence(self) -> int:
        """Count a new sequence; return its attempt number (0 = first)."""
        attempt = self.attempts.get(self.role, -1) + 1
        self.attempts[self.role] = attempt
        return attempt

    def fault(self, kind: str, index: int) -> Fault | None:
        """The fault of `kind` hitting frame `index` in the current attempt, if any."""
        attempt = self.attempts.get(self.role, 0)
        for f in self.faults:
            if f.kind == kind and f.segment == index and f.attempt in (None, attempt):
                return f
        return None

    def _render(self) -> np.ndarray:
        raise NotImplementedError

    def frames(self) -> np.ndarray:
        """All frames, ``(N, H, W)`` or ``(1, H, W, 3)``, rendered on first use (read-only)."""
        with self._lock:
            if self._frames is None:
                frames = self._render()
                frames.flags.writeable = False
                self._frames = frames
            return self._frames

    def describe_scene(self) -> dict[str, Any]:
        """The ``part`` and ``simulation`` tables of ``scan.toml``."""
        self.frames()  # fills sim_meta
        width, length, height = self.part.size_mm
        return {
            "part": {
                "name": self.part_name,
                "width_mm": width,
                "length_mm": length,
                "height_mm": height,
            },
            "simulation": {"seed": self.seed, **self.sim_meta},
        }


class SimulatedSLScene(_Scene):
    """A part under the simulated projector–camera pair.

    Parameters
    ----------
    part : str
        Name in :data:`lumiform.sim.PARTS`.
    patterns : PatternSet
        The pattern set the projector will show (rendered all at once).
    camera : OrthographicCamera
        The camera's sensor.
    options : mapping, optional
        rig.toml ``[sl]`` (fields of the simulator's rig).
    albedo : float
        Albedo of the part.
    seed : int
        Seed of the camera noise.
    faults : iterable of Fault
        Faults to inject (``segment`` = pattern index).
    """

    def __init__(
        self,
        part: str,
        patterns: PatternSet,
        *,
        camera: OrthographicCamera,
        options: Mapping[str, Any] | None = None,
        albedo: float = 1.0,
        seed: int = 0,
        faults: Iterable[Fault] = (),
    ) -> None:
        super().__init__(part, seed, faults)
        self.patterns = patterns
        self.camera = camera
        self.options = dict(options or {})
        self.albedo = float(albedo)
        self.index = -1  # pattern on screen (-1: none yet, or `other`)
        self.other: np.ndarray | None = None  # a shown pattern that is not in the set
        self._others: dict[bytes, np.ndarray] = {}

    def _render(self) -> np.ndarray:
        frames, meta = simulate_sl_frames(
            self.part_name,
            self.patterns,
            camera=self.camera,
            options=self.options,
            albedo=self.albedo,
            seed=self.seed,
        )
        self.sim_meta = {"albedo": self.albedo, "structured_light": meta}
        return frames

    def pattern_index(self, pattern: np.ndarray) -> int:
        """Index of `pattern` in the set (-1 if it is not one of them)."""
        stack = self.patterns.stack
        address = pattern.__array_interface__["data"][0]
        step = stack.strides[0]
        base = stack.__array_interface__["data"][0]
        k, rem = divmod(address - base, step)
        if rem == 0 and 0 <= k < len(stack) and pattern.shape == stack.shape[1:]:
            return int(k)  # a view of the set's own pattern: no comparison needed
        for k, candidate in enumerate(stack):
            if candidate.shape == pattern.shape and np.array_equal(candidate, pattern):
                return k
        return -1

    def current(self) -> tuple[np.ndarray, int]:
        """The frame of the pattern on screen and its index (-1: not one of the set)."""
        if self.index >= 0:
            return self.frames()[self.index], self.index
        if self.other is None:
            raise DeviceError(
                "the simulated projector shows nothing yet: show a pattern before triggering."
            )
        key = self.other.tobytes()
        if key not in self._others:  # another pattern (the live preview's white): render it
            one = PatternSet(
                stack=self.other[None],
                scheme=self.patterns.scheme,
                axis=self.patterns.axis,
                roles=("other",),
            )
            frames, _ = simulate_sl_frames(
                self.part_name,
                one,
                camera=self.camera,
                options=self.options,
                albedo=self.albedo,
                seed=self.seed,
            )
            frames.flags.writeable = False
            self._others = {key: frames[0]}  # keep the last one only
        return self._others[key], -1


class SimulatedRingScene(_Scene):
    """A part under the simulated colour ring (seed 000).

    Parameters
    ----------
    part : str
        Name in :data:`lumiform.sim.PARTS`.
    camera : OrthographicCamera
        The colour camera's sensor (one channel per ring).
    options : mapping, optional
        rig.toml ``[ring]``.
    seed : int
        Seed of the camera noise.
    faults : iterable of Fault
        Faults to inject (``segment`` 0).
    """

    def __init__(
        self,
        part: str,
        *,
        camera: OrthographicCamera,
        options: Mapping[str, Any] | None = None,
        seed: int = 0,
        faults: Iterable[Fault] = (),
    ) -> None:
        super().__init__(part, seed, faults)
        self.camera = camera
        self.options = dict(options or {})
        self.ring_meta: dict[str, Any] = {}

    def _render(self) -> np.ndarray:
        image, meta = simulate_ring_frame(
            self.part_name, camera=self.camera, options=self.options, seed=self.seed
        )
        self.ring_meta = meta
        return image[None]

    def current(self) -> tuple[np.ndarray, int]:
        """The colour image and index 0."""
        return self.frames()[0], 0


# --------------------------------------------------------------------------- devices


class SimulatedSLProjector(SimulatedProjector):
    """The simulated projector, telling its :class:`SimulatedSLScene` what it shows.

    Parameters
    ----------
    scene : SimulatedSLScene
        Consulted for ``"show_fails"`` faults; told the index of the pattern shown.
    **kwargs
        Resolution and timing of :class:`~lumiform.acquire.SimulatedProjector`
        (the resolution defaults to the pattern set's).
    """

    def __init__(self, scene: SimulatedSLScene, **kwargs: Any) -> None:
        height, width = scene.patterns.shape
        kwargs.setdefault("width_px", width)
        kwargs.setdefault("height_px", height)
        super().__init__(**kwargs)
        self.scene = scene

    def show(self, pattern: np.ndarray) -> None:
        """Show `pattern`; raise ``DeviceError`` for an injected ``"show_fails"``."""
        arr = np.asarray(pattern)
        index = self.scene.pattern_index(arr)
        if self.scene.fault("show_fails", index):
            raise DeviceError(
                f"projector 'simulated' did not show pattern {index}: the output went away "
                "(injected fault)."
            )
        super().show(arr)
        self.scene.index = index
        self.scene.other = None if index >= 0 else arr.copy()


class SimulatedFrameCamera(SimulatedCameraBase):
    """A camera imaging an SL or colour-ring scene (implements ``Camera``).

    Software trigger (the default) or free run: each trigger exposes the
    scene's current frame (the pattern on screen, or the colour image) with
    the host's monotonic clock as timestamp and a running frame counter;
    ``meta["pattern_index"]`` says which pattern it shows. In hardware-trigger
    mode no frame ever comes (nothing drives its input line).

    Parameters
    ----------
    scene : SimulatedSLScene or SimulatedRingScene
        What it sees.
    exposure_us, gain_db, pixel_format, trigger_mode
        As for :class:`~lumiform.acquire.SimulatedCamera` (recorded and
        range-checked; the brightness is the scene's).
    """

    def __init__(
        self,
        scene: SimulatedSLScene | SimulatedRingScene,
        *,
        exposure_us: float = 10_000.0,
        gain_db: float = 0.0,
        pixel_format: str | None = None,
        trigger_mode: str = "software",
    ) -> None:
        self._channels = 3 if isinstance(scene, SimulatedRingScene) else 1
        self.pixel_formats = _PIXEL_FORMATS[self._channels][scene.camera.bit_depth]
        self.model = "simulated orthographic" + (" colour" if self._channels == 3 else "")
        super().__init__(
            scene,
            exposure_us=exposure_us,
            gain_db=gain_db,
            pixel_format=pixel_format,
            trigger_mode=trigger_mode,
        )

    def sensor(self) -> OrthographicCamera:
        """The scene's camera."""
        return self.scene.camera

    def arm(self) -> None:
        """Start acquisition (a new attempt of the scene), discarding buffered frames."""
        super().arm()
        self.scene.begin_sequence()

    def _make_frame(self) -> tuple[float, Frame] | None:
        scene = self.scene
        image, index = scene.current()
        if scene.fault("no_frame", index):
            return None
        shown = index
        if index > 0 and scene.fault("stale_frame", index):
            shown = index - 1
            image = scene.frames()[shown]
        full = scene.camera.max_value
        if scene.fault("dark", index):
            image = np.zeros_like(image)
        elif scene.fault("saturated", index):
            image = np.full_like(image, full)
        if not scene.fault("duplicate_counter", index) or self._counter == 0:
            self._counter += 1
        late = scene.fault("late", index)
        now = time.monotonic()
        due = now + (late.late_ms / 1000.0 if late else 0.0)
        return due, Frame(image, now, self._counter, {"pattern_index": shown, "role": scene.role})

    def software_trigger(self) -> None:
        """Expose the scene's current frame now."""
        self._check_software_trigger()
        with self._cond:
            if not self._armed:
                raise DeviceError("camera 'simulated' is not armed: call arm() first.")
            made = self._make_frame()
            if made is not None:
                self._queue.append(made)
                self._cond.notify_all()

    def grab(self, timeout_ms: float) -> Frame:
        """Return the next frame, or raise ``DeviceError`` after `timeout_ms`."""
        self._check_armed()
        with self._cond:
            if self.trigger_mode == "free_run" and not self._queue:
                made = self._make_frame()
                if made is not None:
                    self._queue.append(made)
            return self._next_queued(timeout_ms)
