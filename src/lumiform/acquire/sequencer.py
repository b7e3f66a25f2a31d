"""The capture sequencer: one light sequence, one frame per segment, or nothing.

For photometric stereo (seed 002 §5.1, Fig. 48): put the camera in
hardware-trigger mode and arm it, start the controller's sequence (the "T"
command), and collect exactly one frame per segment, each within
``timeout_ms``. The frames of an attempt are then checked:

* count: a missing frame is located (from the simulated camera's lit segment,
  or from a gap of about two frame periods between timestamps) and named;
* order: frame counters and timestamps strictly increasing (a repeated
  counter is a duplicated frame);
* exposure: not dark (at least ``min_lit_fraction`` of the pixels above
  ``dark_level`` of full scale) and not saturated (at most
  ``saturation_fraction`` at full scale).

A faulty attempt is repeated up to ``retries`` times; a controller that has
vanished ends the capture at once (retrying cannot help). The chrome sphere is
then captured the same way, and only when every role succeeded is the scan
built (and written by :func:`lumiform.acquire.capture.capture_scan`, atomic): a
failed capture raises :class:`~lumiform.errors.DeviceError` naming the frame and the
reason, and writes nothing.
"""

from __future__ import annotations

import datetime as _dt
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lumiform.acquire.protocols import Frame
from lumiform.acquire.rig import CaptureSettings, Rig
from lumiform.errors import DeviceError
from lumiform.types import Scan

__all__ = ["CaptureResult", "RoleRecord", "capture_ps"]

Progress = Callable[[str], None]
Present = Callable[[str], None]


def _quiet(_: str) -> None:
    return None


@dataclass(frozen=True)
class RoleRecord:
    """How one role (``"part"``, ``"chrome_sphere"``) was captured.

    Attributes
    ----------
    attempts : int
        Light sequences run (1 = no retry).
    failures : tuple of str
        Why each failed attempt failed.
    frame_counters : tuple of int
        Camera frame counters of the accepted frames.
    timestamps_s : tuple of float
        Camera timestamps of the accepted frames, relative to the first.
    """

    attempts: int
    failures: tuple[str, ...]
    frame_counters: tuple[int, ...]
    timestamps_s: tuple[float, ...]

    def as_dict(self) -> dict[str, Any]:
        """For the ``acquisition`` table."""
        return {
            "attempts": self.attempts,
            "retries": self.attempts - 1,
            "failures": list(self.failures),
            "frame_counters": list(self.frame_counters),
            "timestamps_s": list(self.timestamps_s),
        }


@dataclass(frozen=True)
class CaptureResult:
    """A captured scan and how it was taken.

    Attributes
    ----------
    scan : Scan
        Frames by role and meta (``acquisition`` included).
    roles : dict of str to RoleRecord
        Per role: attempts, failures, counters, timestamps.
    path : pathlib.Path or None
        The scan folder, when written.
    overhead_s : float
        Wall time of the capture minus the time spent inside ``grab``
        waiting for or producing images (the sequencer's own cost).
    """

    scan: Scan
    roles: dict[str, RoleRecord]
    path: Path | None = None
    overhead_s: float = 0.0
    frames: int = field(default=0)


class _FrameFaultError(Exception):
    """One frame of an attempt is bad (retryable)."""

    def __init__(self, index: int, segment: int, n: int, reason: str) -> None:
        super().__init__(f"frame {index} of {n} (segment {segment}): {reason}")


def _full_scale(camera_meta: dict[str, Any], image: np.ndarray) -> int:
    bits = camera_meta.get("bit_depth")
    if isinstance(bits, int) and bits > 0:
        return 2**bits - 1
    return int(np.iinfo(image.dtype).max) if image.dtype.kind in "ui" else 1


_DARK_HINT = {
    "segment": "The segment did not light (check its cable and intensity)",
    "pattern": "The projector did not light the part (check its cable, input and brightness)",
    "ring": "The ring did not light (check its power and cable)",
}
_BRIGHT_HINT = {
    "segment": "the segment's intensity",
    "pattern": "the projector's brightness",
    "ring": "the ring's power",
}


def _check_exposure(
    image: np.ndarray, full: int, settings: CaptureSettings, light: str = "segment"
) -> str | None:
    """Reason a frame is dark or saturated, or None (`light`: what lights the frame)."""
    size = image.size
    lit = np.count_nonzero(image > settings.dark_level * full)
    if lit < settings.min_lit_fraction * size:
        return (
            f"dark: only {lit / size:.2%} of the pixels exceed {settings.dark_level:.0%} of full "
            f"scale ({full}), fewer than {settings.min_lit_fraction:.1%}. {_DARK_HINT[light]} "
            "or the exposure is too short"
        )
    saturated = np.count_nonzero(image >= full)
    if saturated > settings.saturation_fraction * size:
        return (
            f"saturated: {saturated / size:.2%} of the pixels are at full scale ({full}), more "
            f"than {settings.saturation_fraction:.1%}. Shorten the exposure, lower the gain or "
            f"{_BRIGHT_HINT[light]}"
        )
    return None


def _missing(frames: Sequence[Frame], sequence: Sequence[int], period_s: float) -> int:
    """Position in `sequence` of the first frame that did not arrive."""
    lit = [f.meta.get("lit_segment") for f in frames]
    if all(isinstance(s, int) for s in lit):
        for k, segment in enumerate(sequence):
            if k >= len(lit) or lit[k] != segment:
                return k
    for k in range(1, len(frames)):
        gap = frames[k].timestamp_s - frames[k - 1].timestamp_s
        if period_s > 0 and gap > 1.5 * period_s:
            return k
    return len(frames)


def _verify(
    frames: Sequence[Frame],
    sequence: Sequence[int],
    full: int,
    settings: CaptureSettings,
) -> None:
    n = len(sequence)
    for k, frame in enumerate(frames):
        segment = sequence[k]
        lit = frame.meta.get("lit_segment")
        if isinstance(lit, int) and lit != segment:
            raise _FrameFaultError(
                k, segment, n, f"shows segment {lit} (a trigger was missed and the frames shifted)"
            )
        if k:
            prev = frames[k - 1]
            if frame.frame_counter <= prev.frame_counter:
                raise _FrameFaultError(
                    k,
                    segment,
                    n,
                    f"frame counter {frame.frame_counter} does not follow {prev.frame_counter} "
                    "of the previous frame (a duplicated or stale frame)",
                )
            if frame.timestamp_s <= prev.timestamp_s:
                raise _FrameFaultError(
                    k,
                    segment,
                    n,
                    f"timestamp {frame.timestamp_s:.6f} s is not after the previous frame's "
                    f"{prev.timestamp_s:.6f} s (a duplicated or stale frame)",
                )
        reason = _check_exposure(frame.image, full, settings)
        if reason:
            raise _FrameFaultError(k, segment, n, reason)
    shapes = {(f.image.shape, f.image.dtype.str) for f in frames}
    if len(shapes) > 1:
        raise _FrameFaultError(
            n - 1, sequence[-1], n, f"frames differ in shape or dtype: {sorted(shapes)}"
        )


def _capture_role(
    rig: Rig, role: str, settings: CaptureSettings, progress: Progress
) -> tuple[list[Frame], RoleRecord, float]:
    camera, light = rig.camera, rig.light
    sequence = list(getattr(light, "sequence", range(light.n_channels)))
    n = len(sequence)
    period_s = light.timing.frame_period_us * 1e-6
    full_meta = {**camera.describe(), **rig.camera_meta}
    failures: list[str] = []
    grab_s = 0.0
    for attempt in range(settings.retries + 1):
        progress(f"{role}: light sequence, attempt {attempt + 1} of {settings.retries + 1}")
        camera.arm()
        frames: list[Frame] = []
        try:
            try:
                light.start()
            except DeviceError as err:
                light.check()  # a vanished controller raises here: not retryable
                # it answers but did not acknowledge: let a sequence it may have run pass
                time.sleep(n * period_s + settings.timeout_ms / 1000.0)
                raise _FrameFaultError(
                    0, sequence[0], n, f"the light sequence did not start ({err})"
                ) from None
            for k in range(n):
                t0 = time.perf_counter()
                try:
                    frames.append(camera.grab(settings.timeout_ms))
                except DeviceError as err:
                    try:
                        light.check()
                    except DeviceError as gone:
                        raise DeviceError(
                            f"capture of {role!r} failed at frame {k} of {n} (segment "
                            f"{sequence[k]}): no frame within {settings.timeout_ms:g} ms, and "
                            f"the light controller is gone: {gone}"
                        ) from gone
                    missing = _missing(frames, sequence, period_s)
                    raise _FrameFaultError(
                        missing,
                        sequence[missing],
                        n,
                        f"no frame within {settings.timeout_ms:g} ms (received {len(frames)} of "
                        f"{n}: a dropped trigger, a late frame or a camera timeout; {err} "
                        "Check the strobe-to-camera trigger wiring and the camera's trigger "
                        "source, or raise `[capture] timeout_ms`)",
                    ) from None
                finally:
                    grab_s += time.perf_counter() - t0
            _verify(frames, sequence, _full_scale(full_meta, frames[0].image), settings)
        except _FrameFaultError as fault:
            failures.append(f"attempt {attempt + 1}: {fault}")
            continue
        finally:
            camera.disarm()
        t_first = frames[0].timestamp_s
        record = RoleRecord(
            attempts=attempt + 1,
            failures=tuple(failures),
            frame_counters=tuple(int(f.frame_counter) for f in frames),
            timestamps_s=tuple(round(f.timestamp_s - t_first, 9) for f in frames),
        )
        return frames, record, grab_s
    tries = settings.retries + 1
    raise DeviceError(
        f"capture of {role!r} failed after {tries} attempt{'s' if tries > 1 else ''} (no scan "
        f"written): " + "; ".join(failures)
    )


def _present(rig: Rig, role: str, present_target: Present | None) -> None:
    if rig.stage is not None:
        rig.stage.present(role)
    elif present_target is not None:
        present_target(role)
    elif role != "part":
        raise DeviceError(
            f"the rig cannot put the {role.replace('_', ' ')} under the camera by itself: pass "
            "`present_target` (the command line asks the operator), or set "
            '`[capture] calibration = "none"` and give `[light] directions` in rig.toml.'
        )


def capture_ps(
    rig: Rig,
    /,
    *,
    settings: CaptureSettings | None = None,
    present_target: Present | None = None,
    progress: Progress = _quiet,
) -> CaptureResult:
    """Capture a photometric-stereo scan (part, then chrome sphere) in memory.

    Parameters
    ----------
    rig : Rig
        From :func:`lumiform.acquire.open_rig` or :func:`lumiform.acquire.simulated_rig`
        (opened and closed here).
    settings : CaptureSettings, optional
        Overrides ``rig.settings``.
    present_target : callable, optional
        ``present_target(role)`` puts the part or the chrome sphere under the
        camera on a rig without a stage (the CLI asks the operator).
    progress : callable, optional
        Called with a short message before each sequence.

    Returns
    -------
    CaptureResult
        ``scan.meta`` has the layout of :func:`lumiform.sim.simulate_ps_scan`
        (``modality``, ``camera``, ``lights``, ``calibration``, and ``part``/
        ``simulation`` on the simulated rig) plus ``acquisition``.

    Raises
    ------
    DeviceError
        A role failed on every attempt (each attempt's failing frame and reason
        are listed), or a device vanished or cannot be opened.
    InputError
        The camera's exposure outlasts the strobe, or a setting is out of range.

    Examples
    --------
    >>> from lumiform.acquire import simulated_rig
    >>> from lumiform.sim import OrthographicCamera, PhotometricRig
    >>> small = PhotometricRig(camera=OrthographicCamera(64, 64, (1.25, 1.25)), supersample=1)
    >>> result = capture_ps(simulated_rig("cube-20", rig=small))
    >>> {k: v.shape for k, v in result.scan.frames.items()}
    {'part': (4, 64, 64), 'chrome_sphere': (4, 64, 64)}
    """
    settings = settings or rig.settings
    camera, light = rig.camera, rig.light
    light.timing.check_exposure(camera.exposure_us)
    roles = ["part"] + (["chrome_sphere"] if settings.calibration == "chrome_sphere" else [])
    started = _dt.datetime.now(_dt.UTC).replace(microsecond=0)
    t_start = time.perf_counter()
    stacks: dict[str, np.ndarray] = {}
    records: dict[str, RoleRecord] = {}
    grab_total = 0.0
    with rig:
        camera.trigger_mode = "hardware"
        for role in roles:
            _present(rig, role, present_target)
            frames, record, grab_s = _capture_role(rig, role, settings, progress)
            stacks[role] = np.stack([f.image for f in frames])
            records[role] = record
            grab_total += grab_s
        camera_meta = {**camera.describe(), **rig.camera_meta}
        light_meta = light.describe()
    elapsed = time.perf_counter() - t_start
    meta: dict[str, Any] = {
        "modality": "photometric_stereo",
        "camera": camera_meta,
        "lights": dict(rig.lights_meta),
    }
    if "chrome_sphere" in stacks:
        meta["calibration"] = {"chrome_sphere": {"radius_mm": rig.sphere_radius_mm}}
    meta.update(rig.extra_meta)
    meta["acquisition"] = {
        "rig": rig.name,
        "rig_file": rig.source or "",
        "backends": {"camera": camera.name, "light": light.name},
        "camera": {
            "exposure_us": float(camera.exposure_us),
            "gain_db": float(camera.gain_db),
            "pixel_format": camera.pixel_format,
            "trigger_mode": camera.trigger_mode,
        },
        "light": light_meta,
        "settings": settings.as_dict(),
        "started_utc": started.isoformat(),
        "duration_s": round(elapsed, 6),
        "retries": sum(r.attempts - 1 for r in records.values()),
        "roles": {role: r.as_dict() for role, r in records.items()},
    }
    n_frames = sum(s.shape[0] for s in stacks.values())
    return CaptureResult(
        Scan(frames=stacks, meta=meta), records, None, max(elapsed - grab_total, 0.0), n_frames
    )
