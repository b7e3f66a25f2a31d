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

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
