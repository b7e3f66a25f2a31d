"""What the inspection layer keeps: the results database and the recipe, model and result files.

* :mod:`~lumiform.store.sql` — the ``inspections`` table and the queries both
  backends share, the :class:`Store` interface;
* :mod:`~lumiform.store.sqlite` — an embedded SQLite file (the default);
* :mod:`~lumiform.store.postgres` — a PostgreSQL server, for several stations
  (``pip install 'lumiform[postgres]'``);
* :mod:`~lumiform.store.backends` — :func:`open_store` picks one from a path or URL;
* :mod:`~lumiform.store.export` — stored inspections as CSV;
* :mod:`~lumiform.store.files` — recipe files and their references (height
  map, CAD, golden model), golden models as ``.npz`` and results as JSON.

It sits above :mod:`lumiform.inspect` (it stores its records) and below the
pipeline, reports and the station. Every reader raises
:class:`~lumiform.errors.InputError` naming the file or store, the problem and
the fix; every file is written atomically.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
