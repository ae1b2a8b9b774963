"""The episode store: trajectories and their metadata in a folder of Parquet files.

A store is a folder holding a manifest ``_robomem_store.json`` (format name and
version) and part files ``part-<utc timestamp>-<uuid8>.parquet``. Every call of
:func:`write_episodes` adds exactly one part file, written to a hidden temporary file
in the same folder, flushed to disk and then renamed into place with
:func:`os.replace`. A reader therefore sees each write completely or not at all, and
two processes appending at the same time never touch the same file. Readers list the
part files whose names match the pattern above, sorted by name; the timestamp in the
name makes that the order in which they were written. Temporary files (hidden, ending
in ``.tmp``) and anything else in the folder are ignored.

An episode is stored once. Its identity is its task id (``meta["task_id"]``), its
frame and reference, and the files it was cut from (``meta["sources"]``, compared as
absolute paths, a relative one taken from the current folder, in any order).
:func:`write_episodes` does not store again an episode the store already holds, nor
one given twice; it counts them (:attr:`Written.skipped`). With ``mode="replace"`` the
new episode replaces the stored one instead: the new part is put in place first, then
every part that held an old copy is rewritten without it (through a temporary file and
:func:`os.replace`, keeping its name and so its place in the order). A write
interrupted between the two leaves both copies, never neither. Trajectories without a
string task id have no identity to compare and are always stored.

One writer at a time. Every write holds the store's writer lock (``flock`` on the
file ``.lock`` in the folder, :func:`writing`) from reading what the store holds to
putting its part in place, so two processes (or threads) writing one store at once
take turns, and the second sees what the first wrote: an episode both write is stored
once. A writer waits for the lock up to ``timeout`` seconds (30 by default), then
raises :class:`~robomem.errors.StoreBusyError` with nothing written. The lock is the
kernel's: a writer that is killed releases it, and what it had not yet renamed into
place (hidden temporary files) is removed by the next writer. Readers take no lock.
On Windows there is no such lock and writers must not overlap.

Schema of a part file, one row per trajectory:

============== ========================================= ==================================
column         Arrow type                                content
============== ========================================= ==================================
episode_id     string                                    ``meta["task_id"]`` when it is a
                                                         string, else a random uuid (hex)
frame          string                                    :attr:`Trajectory.frame`
reference      string                                    :attr:`Trajectory.reference`
times          list<float64>                             ``times``, n values
positions      list<fixed_size_list<float64, 3>>         ``positions``, n rows of x, y, z
orientations   list<fixed_size_list<float64, 4>>, null   ``orientations`` (x, y, z, w), or
                                                         null when there are none
meta_json      string                                    ``meta`` as JSON, sorted keys
task_id        string, null                              promoted from ``meta``
task_type      string, null                              promoted from ``meta``
context        string, null                              promoted from ``meta``
outcome        string, null                              promoted from ``meta``
start          float64, null                             promoted from ``meta``
end            float64, null                             promoted from ``meta``
============== ========================================= ==================================

The promoted columns exist so that a store can be queried (with pyarrow, DuckDB,
Polars, or the ``where`` argument of :func:`read_episodes`) without parsing JSON; the
string columns hold the meta value when it is a string and are null otherwise, except
``outcome``, which also takes ``"succeeded"``/``"failed"`` from a boolean or from a
mapping with a boolean ``"succeeded"`` entry. ``start`` and ``end`` hold numeric meta
values. ``meta_json`` is the only source of ``meta`` on reading.

Round trip. Floats are stored as IEEE-754 doubles, so times, positions and
orientations come back bit for bit (``-0.0`` included). ``meta`` must be
JSON-compatible: mappings with string keys, lists, strings, integers, finite floats,
booleans and None. It comes back equal, with two changes that JSON makes: tuples come
back as lists and mappings as dicts. Anything else (NaN, infinity, a numpy integer, an
object, a non-string key) raises :class:`~robomem.errors.UsageError` before anything
is written. Nothing is ever unpickled on reading.

The package, bottom to top (each module importing only those listed before it; a
setting such as ``LOCK_TIMEOUT`` is read in the module that defines it, ``lock``):

``schema``
    the format's name and version, the Arrow schema of a part, ``WHERE_COLUMNS``, the
    most rows a row group holds.
``encode``
    meta as plain JSON, the promoted columns, an episode's identity; trajectories into
    record batches and row groups.
``folder``
    atomic writes, the part files' names and order, the manifest, foreign files, the
    store opened for writing or reading.
``lock``
    :func:`writing`: the writer lock (``flock`` on ``.lock``), leftovers removed.
``parts``
    one part file read: its rows' identities, its columns and footer checked.
``write``
    :func:`write_episodes`, :class:`Written`, a part rewritten without some rows.
``split``
    one write split over several tasks (robomem.ingest's distributed ingest).
``check``
    :func:`check_store`, :func:`list_parts`.
``read``
    :func:`iter_episodes`, :func:`read_episodes`, the ``where`` filters.
"""

from __future__ import annotations

from robomem.io.store.check import check_store, list_parts
from robomem.io.store.encode import FloatArray as FloatArray
from robomem.io.store.folder import LOCK_NAME as LOCK_NAME
from robomem.io.store.folder import MANIFEST_NAME
from robomem.io.store.lock import LOCK_TIMEOUT as LOCK_TIMEOUT
from robomem.io.store.lock import writing
from robomem.io.store.read import Where as Where
from robomem.io.store.read import iter_episodes, read_episodes
from robomem.io.store.schema import MAX_GROUP_ROWS as MAX_GROUP_ROWS
from robomem.io.store.schema import SCHEMA, STORE_FORMAT, STORE_VERSION, WHERE_COLUMNS
from robomem.io.store.split import discard_split_write as discard_split_write
from robomem.io.store.split import finish_split_write as finish_split_write
from robomem.io.store.split import job_part_names as job_part_names
from robomem.io.store.split import stored_keys as stored_keys
from robomem.io.store.split import write_named_part as write_named_part
from robomem.io.store.write import WriteMode as WriteMode
from robomem.io.store.write import Written, write_episodes

__all__ = [
    "MANIFEST_NAME",
    "SCHEMA",
    "STORE_FORMAT",
    "STORE_VERSION",
    "WHERE_COLUMNS",
    "Written",
    "check_store",
    "iter_episodes",
    "list_parts",
    "read_episodes",
    "write_episodes",
    "writing",
]
