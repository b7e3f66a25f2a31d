"""The station: one rig, its recipes and the production loop around the pipeline.

Above :mod:`lumiform.pipeline` and below the command line (DESIGN.md). The web
application of ``lumiform serve`` is :mod:`lumiform.station.web`; it needs the
``web`` extra (``pip install 'lumiform[web]'``) and is imported only by that
command, so the rest of lumiform works without FastAPI.
"""

from __future__ import annotations
