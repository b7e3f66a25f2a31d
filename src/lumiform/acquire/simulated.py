"""The simulated rig: a camera, a ring-light controller and a projector on :mod:`lumiform.sim`.

The default backend everywhere (STYLE.md rule 12) and the fixture of the
tests. The pieces are wired like the seed's rig (002 §4.3): the controller's
strobe output drives the camera's input line, modelled by :class:`TriggerLine`.
When a segment is strobed the line pulses with the segment number; a camera in
hardware-trigger mode then delivers the image of that segment of the current
scene.

Reproducibility: :class:`SimulatedScene` renders each role (``"part"``, then
``"chrome_sphere"``) once, drawing from one ``numpy.random.default_rng(seed)``
in the same order as :func:`lumiform.sim.simulate_ps_scan`, so a capture gives
bit-identical images to the simulation with the same rig and seed, also after
a retried sequence (a retry sees the same noise realisation).

Faults for the tests are listed as :class:`Fault` records on the scene:
``"drop_trigger"`` and ``"late"`` act on the controller's pulse,
``"no_frame"``, ``"duplicate_counter"``, ``"dark"`` and ``"saturated"`` on
the camera's frame.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Self

import numpy as np

from lumiform._checks import check_choice, check_positive
from lumiform.acquire.protocols import TRIGGER_MODES, Frame, StrobeTiming
from lumiform.errors import DeviceError, InputError
from lumiform.sim import PhotometricRig, get_part, render_chrome_sphere, render_photometric

__all__ = [
    "EXPOSURE_RANGE_US",
    "FAULT_KINDS",
    "GAIN_RANGE_DB",
    "ROLES",
    "Fault",
    "SimulatedCamera",
    "SimulatedLightController",
    "SimulatedProjector",
    "SimulatedScene",
    "TriggerLine",
]

ROLES = ("part", "chrome_sphere")
"""Scenes the simulated rig can put under the camera, in rendering order."""

FAULT_KINDS = (
    "drop_trigger",
    "late",
    "no_frame",
    "duplicate_counter",
    "dark",
    "saturated",
    "show_fails",
    "stale_frame",
)
"""Faults :class:`Fault` can inject (the last two: structured light, see
:mod:`lumiform.acquire.sim_modalities`)."""

EXPOSURE_RANGE_US = (16.0, 1_000_000.0)
"""Exposure range of the simulated camera (that of a Basler acA1300-30gm, rounded)."""

GAIN_RANGE_DB = (0.0, 24.0)
"""Gain range of the simulated camera."""

_PIXEL_FORMATS = {8: ("Mono8",), 12: ("Mono12", "Mono16"), 16: ("Mono16",)}


@dataclass(frozen=True)
class Fault:
    """One injected fault.

    Parameters
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    segment : int
        The segment (position in the light sequence) it hits; for structured
        light the pattern index, for the colour ring 0.
    role : str
        The scene it hits (``"part"`` or ``"chrome_sphere"``).
    attempt : int or None
        The capture attempt of that role it hits (0 = the first); None = every
        attempt, so retries cannot cure it.
    late_ms : float
        For ``"late"``: how much later than due the frame arrives.
    """

    kind: str
    segment: int
    role: str = "part"
    attempt: int | None = 0
    late_ms: float = 0.0

    def __post_init__(self) -> None:
        check_choice(self.kind, FAULT_KINDS, "kind")
        check_choice(self.role, ROLES, "role")


class SimulatedScene:
    """What is under the simulated camera: a library part or the chrome sphere.

    Parameters
    ----------
    part : str
        Name in :data:`lumiform.sim.PARTS`.
    rig : PhotometricRig, optional
        Camera, ring and materials (the demo rig by default).
    seed : int
        Seed of the noise generator, as in :func:`lumiform.sim.simulate_ps_scan`.
    faults : iterable of Fault
        Faults to inject.
    """

    def __init__(
        self,
        part: str = "pyramid-50",
        *,
        rig: PhotometricRig | None = None,
        seed: int = 0,
        faults: Iterable[Fault] = (),
    ) -> None:
        self.part = get_part(part)
        self.part_name = part
        self.rig = rig or PhotometricRig()
        self.seed = int(seed)
        self.faults = tuple(faults)
        self.role = "part"
        self.attempts: dict[str, int] = {}
        self._rng = np.random.default_rng(self.seed)
        self._stacks: dict[str, np.ndarray] = {}
        self._lock = threading.Lock()

    def present(self, role: str) -> None:
        """Put `role` under the camera (``"part"`` or ``"chrome_sphere"``)."""
        self.role = check_choice(role, ROLES, "role")

    def stack(self, role: str) -> np.ndarray:
        """The rendered ``(K, H, W)`` stack of `role` (rendered on first use, read-only)."""
        check_choice(role, ROLES, "role")
        with self._lock:
            for name in ROLES[: ROLES.index(role) + 1]:  # keep the RNG order of simulate_ps_scan
                if name not in self._stacks:
                    if name == "part":
                        images = render_photometric(self.part, self.rig, self._rng)
                    else:
                        images = render_chrome_sphere(self.rig, self._rng)
                    images.flags.writeable = False
                    self._stacks[name] = images
            return self._stacks[role]

    def begin_sequence(self) -> int:
        """Count a new light sequence of the current role; return its attempt number."""
        attempt = self.attempts.get(self.role, -1) + 1
        self.attempts[self.role] = attempt
        return attempt

    def fault(self, kind: str, segment: int) -> Fault | None:
        """The fault of `kind` hitting `segment` in the current attempt, if any."""
        attempt = self.attempts.get(self.role, 0)
        for f in self.faults:
            if (
                f.kind == kind
                and f.segment == segment
                and f.role == self.role
                and f.attempt in (None, attempt)
            ):
                return f
        return None

    def describe(self) -> dict[str, Any]:
        """The ``part`` and ``simulation`` tables of ``scan.toml`` (as simulate_ps_scan)."""
        width, length, height = self.part.size_mm
        return {
            "part": {
                "name": self.part_name,
                "width_mm": width,
                "length_mm": length,
                "height_mm": height,
            },
            "simulation": {
                "seed": self.seed,
                "exposure": self.rig.exposure,
                "shadows": self.rig.shadows,
            },
        }


Listener = Callable[[int, float, float], None]


class TriggerLine:
    """The wire from the controller's strobe output to the camera's input line.

    ``pulse(segment, timestamp_s, late_s)`` tells every connected camera that
    `segment` is lit and the trigger edge happened at `timestamp_s`; `late_s`
    delays delivery (a fault). ``lit`` is the last segment strobed.
    """

    def __init__(self) -> None:
        self._listeners: list[Listener] = []
        self.lit = 0

    def connect(self, listener: Listener) -> None:
        """Call `listener(segment, timestamp_s, late_s)` on every pulse."""
        self._listeners.append(listener)

    def pulse(self, segment: int, timestamp_s: float, late_s: float = 0.0) -> None:
        """Fire the line."""
        self.lit = segment
        for listener in self._listeners:
            listener(segment, timestamp_s, late_s)


def _check_range(value: float, bounds: tuple[float, float], name: str, device: str) -> float:
    low, high = bounds
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` of {device} must be a number; got {value!r}.") from None
    if not low <= number <= high:
        raise InputError(
            f"`{name}` of {device} must be in [{low:g}, {high:g}]; got {number:g}. "
            "Set a value in that range in rig.toml."
        )
    return number


class SimulatedCameraBase:
    """What the simulated cameras share: settings, life cycle, the frame queue.

    A subclass sets :attr:`pixel_formats` and :attr:`model` (for :meth:`describe`)
    before calling ``__init__``'s settings, gives the sensor model as
    :meth:`sensor` and makes its frames (``_queue`` holds ``(due time, Frame)``
    pairs, guarded by ``_cond``).

    Parameters
    ----------
    scene
        What it sees.
    exposure_us, gain_db : float
        Recorded and range-checked (:data:`EXPOSURE_RANGE_US`,
        :data:`GAIN_RANGE_DB`); the brightness comes from the scene, so
        captures match the simulation.
    pixel_format : str, optional
        One of :attr:`pixel_formats` (default the first).
    trigger_mode : str
        One of :data:`TRIGGER_MODES`.
    """

    #: The pixel formats this camera offers (GenICam names; set by the subclass).
    pixel_formats: tuple[str, ...] = ()
    #: The ``model`` entry of :meth:`describe`.
    model = "simulated orthographic"

    def __init__(
        self,
        scene: Any,
        *,
        exposure_us: float,
        gain_db: float,
        pixel_format: str | None,
        trigger_mode: str,
    ) -> None:
        self.name = "simulated"
        self.scene = scene
        self._cond = threading.Condition()
        self._queue: list[tuple[float, Frame]] = []
        self._counter = 0
        self._armed = False
        self._open = False
        self.exposure_us = exposure_us
        self.gain_db = gain_db
        self.pixel_format = pixel_format or self.pixel_formats[0]
        self.trigger_mode = trigger_mode

    def sensor(self) -> Any:
        """The simulated sensor (resolution, pixel size, bit depth, noise)."""
        raise NotImplementedError

    # settings -------------------------------------------------------------
    @property
    def exposure_us(self) -> float:
        """Exposure time in µs."""
        return self._exposure_us

    @exposure_us.setter
    def exposure_us(self, value: float) -> None:
        self._exposure_us = _check_range(value, EXPOSURE_RANGE_US, "exposure_us", "camera")

    @property
    def gain_db(self) -> float:
        """Analogue gain in dB."""
        return self._gain_db

    @gain_db.setter
    def gain_db(self, value: float) -> None:
        self._gain_db = _check_range(value, GAIN_RANGE_DB, "gain_db", "camera")

    @property
    def pixel_format(self) -> str:
        """GenICam pixel format name."""
        return self._pixel_format

    @pixel_format.setter
    def pixel_format(self, value: str) -> None:
        self._pixel_format = check_choice(value, self.pixel_formats, "pixel_format")

    @property
    def trigger_mode(self) -> str:
        """``"software"``, ``"hardware"`` or ``"free_run"``."""
        return self._trigger_mode

    @trigger_mode.setter
    def trigger_mode(self, value: str) -> None:
        self._trigger_mode = check_choice(value, TRIGGER_MODES, "trigger_mode")

    # life cycle -----------------------------------------------------------
    def open(self) -> None:
        """Connect (nothing to do for the simulation)."""
        self._open = True

    def close(self) -> None:
        """Disconnect."""
        self.disarm()
        self._open = False

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def arm(self) -> None:
        """Start acquisition, discarding frames buffered before."""
        if not self._open:
            raise DeviceError("camera 'simulated' is not open: call open() or use `with camera:`.")
        with self._cond:
            self._queue.clear()
            self._armed = True

    def disarm(self) -> None:
        """Stop acquisition."""
        with self._cond:
            self._armed = False

    # frames ---------------------------------------------------------------
    def _check_software_trigger(self) -> None:
        if self.trigger_mode != "software":
            raise DeviceError(
                f"camera 'simulated' is in trigger_mode {self.trigger_mode!r}; set "
                "trigger_mode = 'software' to trigger it from the program."
            )

    def _next_queued(self, timeout_ms: float) -> Frame:
        """The first queued frame that is due, waiting up to `timeout_ms` (hold ``_cond``)."""
        deadline = time.monotonic() + timeout_ms / 1000.0
        while True:
            now = time.monotonic()
            if self._queue and self._queue[0][0] <= now:
                return self._queue.pop(0)[1]
            if now >= deadline:
                raise DeviceError(
                    f"camera 'simulated' delivered no frame within {timeout_ms:g} ms "
                    f"(trigger_mode {self.trigger_mode!r})."
                )
            due = self._queue[0][0] if self._queue else deadline
            self._cond.wait(max(min(due, deadline) - now, 0.0))

    def _check_armed(self) -> None:
        if not self._armed:
            raise DeviceError("camera 'simulated' is not armed: call arm() before grab().")

    def describe(self) -> dict[str, Any]:
        """The ``[camera]`` table, as the simulator writes it into a scan."""
        cam = self.sensor()
        return {
            "model": self.model,
            "resolution_px": [cam.width_px, cam.height_px],
            "pixel_size_mm": list(cam.pixel_size_mm),
            "bit_depth": cam.bit_depth,
            "full_well_e": cam.full_well_e,
            "read_noise_e": cam.read_noise_e,
        }

    def settings(self) -> dict[str, Any]:
        """Exposure, gain, pixel format and trigger mode."""
        return {
            "exposure_us": self.exposure_us,
            "gain_db": self.gain_db,
            "pixel_format": self.pixel_format,
            "trigger_mode": self.trigger_mode,
        }


class SimulatedCamera(SimulatedCameraBase):
    """A camera that images a :class:`SimulatedScene` (implements ``Camera``).

    Parameters
    ----------
    scene : SimulatedScene
        What it sees; its rig's ``camera`` gives resolution and bit depth.
    line : TriggerLine, optional
        Its input line (a new one by default; connect a controller to it).
    exposure_us, gain_db : float
        Recorded and range-checked (:data:`EXPOSURE_RANGE_US`,
        :data:`GAIN_RANGE_DB`); the brightness comes from the scene's
        ``rig.exposure``, so captures match the simulation.
    pixel_format : str
        ``"Mono8"`` for an 8-bit rig camera, ``"Mono12"``/``"Mono16"`` otherwise.
    trigger_mode : str
        One of :data:`TRIGGER_MODES`.
    """

    def __init__(
        self,
        scene: SimulatedScene,
        *,
        line: TriggerLine | None = None,
        exposure_us: float = 10_000.0,
        gain_db: float = 0.0,
        pixel_format: str | None = None,
        trigger_mode: str = "hardware",
    ) -> None:
        self.pixel_formats = _PIXEL_FORMATS[scene.rig.camera.bit_depth]
        super().__init__(
            scene,
            exposure_us=exposure_us,
            gain_db=gain_db,
            pixel_format=pixel_format,
            trigger_mode=trigger_mode,
        )
        self.line = line or TriggerLine()
        self.line.connect(self._on_trigger)

    def sensor(self) -> Any:
        """The rig's camera."""
        return self.scene.rig.camera

    def _make_frame(self, segment: int, timestamp_s: float) -> Frame | None:
        scene = self.scene
        if scene.fault("no_frame", segment):
            return None
        image = scene.stack(scene.role)[segment]
        full = scene.rig.camera.max_value
        if scene.fault("dark", segment):
            image = np.zeros_like(image)
        elif scene.fault("saturated", segment):
            image = np.full_like(image, full)
        if not scene.fault("duplicate_counter", segment) or self._counter == 0:
            self._counter += 1
        return Frame(
            image,
            timestamp_s,
            self._counter,
            {"lit_segment": segment, "role": scene.role},
        )

    def _on_trigger(self, segment: int, timestamp_s: float, late_s: float) -> None:
        if self.trigger_mode != "hardware":
            return  # a camera not in hardware-trigger mode ignores its input line
        with self._cond:
            if not self._armed:
                return
            frame = self._make_frame(segment, timestamp_s)
            if frame is not None:
                self._queue.append((time.monotonic() + late_s, frame))
                self._cond.notify_all()

    def software_trigger(self) -> None:
        """Expose the segment lit last, now."""
        self._check_software_trigger()
        with self._cond:
            frame = self._make_frame(self.line.lit, time.monotonic())
            if frame is not None:
                self._queue.append((time.monotonic(), frame))
                self._cond.notify_all()

    def grab(self, timeout_ms: float) -> Frame:
        """Return the next frame, or raise ``DeviceError`` after `timeout_ms`."""
        self._check_armed()
        if self.trigger_mode == "free_run":
            with self._cond:
                frame = self._make_frame(self.line.lit, time.monotonic())
            if frame is not None:
                return frame
        with self._cond:
            return self._next_queued(timeout_ms)


class SimulatedLightController:
    """The simulated ring-light controller (implements ``LightController``).

    ``start`` strobes the sequence at once (no real waiting) and pulses the
    trigger line with timestamps on the controller's time line
    ``t_start + delay_us + k · frame_period_us``; a ``"late"`` fault delivers
    the frame `late_ms` later in wall-clock time.

    Parameters
    ----------
    scene : SimulatedScene
        Consulted for faults and attempt counts.
    line : TriggerLine
        The camera's input line.
    timing : StrobeTiming, optional
        Strobe and trigger timing.
    intensities : sequence of float, optional
        Per segment, in [0, 1] (recorded; the scene's ring sets the rendering).
    """

    def __init__(
        self,
        scene: SimulatedScene,
        line: TriggerLine,
        *,
        timing: StrobeTiming | None = None,
        intensities: Sequence[float] | None = None,
    ) -> None:
        self.name = "simulated"
        self.scene = scene
        self.line = line
        self.timing = timing or StrobeTiming()
        self.n_channels = scene.rig.ring.n_segments
        values = tuple(float(v) for v in (intensities or (1.0,) * self.n_channels))
        if len(values) != self.n_channels or not all(0.0 <= v <= 1.0 for v in values):
            raise InputError(
                f"`intensities` must be {self.n_channels} values in [0, 1]; got {list(values)}."
            )
        self.intensities = values
        self.sequence: tuple[int, ...] = tuple(range(self.n_channels))
        self._open = False

    def open(self) -> None:
        """Connect (nothing to do)."""
        self._open = True

    def close(self) -> None:
        """Disconnect."""
        self._open = False

    def __enter__(self) -> SimulatedLightController:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_sequence(self, channels: Sequence[int]) -> None:
        """Strobe these segments in this order."""
        chosen = tuple(int(c) for c in channels)
        bad = [c for c in chosen if not 0 <= c < self.n_channels]
        if bad or not chosen:
            raise InputError(
                f"light sequence must list segments in 0..{self.n_channels - 1}; "
                f"got {list(chosen)}."
            )
        self.sequence = chosen

    def start(self) -> None:
        """Strobe the sequence once."""
        self.check()
        self.scene.begin_sequence()
        t0 = time.monotonic()
        t = self.timing
        for k, segment in enumerate(self.sequence):
            if self.scene.fault("drop_trigger", segment):
                continue
            late = self.scene.fault("late", segment)
            late_s = late.late_ms / 1000.0 if late else 0.0
            stamp = t0 + (t.delay_us + k * t.frame_period_us) * 1e-6 + late_s
            self.line.pulse(segment, stamp, late_s)

    def check(self) -> None:
        """Raise ``DeviceError`` if not open."""
        if not self._open:
            raise DeviceError(
                "light controller 'simulated' is not open: call open() or use `with light:`."
            )

    def describe(self) -> dict[str, Any]:
        """Backend, intensities, sequence and timing."""
        return {
            "backend": "simulated",
            "intensities": list(self.intensities),
            "sequence": list(self.sequence),
            **self.timing.as_dict(),
        }


class SimulatedProjector:
    """A projector that remembers what it shows (implements ``Projector``).

    Parameters
    ----------
    width_px, height_px : int
        Resolution.
    refresh_hz : float
        Refresh rate.
    settle_frames : float
        Refresh periods to wait after ``show`` (2: the frame being scanned
        out, then the new one).
    latency_ms : float
        Further display latency (input lag) added to the settle time.

    Examples
    --------
    >>> p = SimulatedProjector(width_px=8, height_px=4, refresh_hz=60.0)
    >>> p.show(np.zeros((4, 8), dtype=np.uint8)); round(p.settle_ms, 1)
    33.3
    """

    def __init__(
        self,
        *,
        width_px: int = 1280,
        height_px: int = 800,
        refresh_hz: float = 60.0,
        settle_frames: float = 2.0,
        latency_ms: float = 0.0,
    ):
        self.name = "simulated"
        self.width_px = int(width_px)
        self.height_px = int(height_px)
        self.refresh_hz = check_positive(refresh_hz, "projector.refresh_hz")
        self.settle_frames = check_positive(settle_frames, "projector.settle_frames")
        self.latency_ms = check_positive(latency_ms, "projector.latency_ms", allow_zero=True)
        self.pattern: np.ndarray | None = None
        self.shown = 0

    @property
    def settle_ms(self) -> float:
        """``settle_frames`` refresh periods plus ``latency_ms``."""
        return self.settle_frames * 1000.0 / self.refresh_hz + self.latency_ms

    def open(self) -> None:
        """Nothing to open."""

    def close(self) -> None:
        """Nothing to close."""

    def __enter__(self) -> SimulatedProjector:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def show(self, pattern: np.ndarray) -> None:
        """Keep `pattern` as the one on screen."""
        arr = np.asarray(pattern)
        if arr.shape[:2] != (self.height_px, self.width_px) or arr.ndim not in (2, 3):
            raise InputError(
                f"`pattern` must be {self.height_px}x{self.width_px} pixels (height x width); "
                f"got shape {arr.shape}."
            )
        self.pattern = arr
        self.shown += 1

    def describe(self) -> dict[str, Any]:
        """The ``[projector]`` table of ``scan.toml``."""
        return {
            "backend": self.name,
            "resolution_px": [self.width_px, self.height_px],
            "refresh_hz": self.refresh_hz,
            "settle_frames": self.settle_frames,
            "latency_ms": self.latency_ms,
            "settle_ms": round(self.settle_ms, 6),
        }
