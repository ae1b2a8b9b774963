"""Readers of two public labelled motion datasets, used to evaluate clustering.

**UEA/UCR ``.ts`` format** (:func:`read_ts`), as ArticularyWordRecognition ships it: ``#``
comment lines; a header of ``@tag value`` lines (``@problemName``, ``@timeStamps``,
``@missing``, ``@univariate``, ``@dimensions``, ``@equalLength``, ``@seriesLength``,
``@classLabel true <labels…>``) ended by ``@data``; then one series a line, its channels
separated by ``:`` and the values of a channel by ``,``, the class label last
(``ch1vals:ch2vals:…:label``). Every channel of one series must have the same length,
which becomes the series' ``(length, channels)`` array. Time-stamped data
(``@timeStamps true``) is not supported.

**LIBRAS Movement** (:func:`read_libras`), the UCI CSV file ``movement_libras.data``:
each row is 90 coordinates of 45 points, interleaved as the ``.names`` file says
(``x1, y1, x2, y2, …, x45, y45``), then the class (an integer 1..15). The copy in the
shared data has a bogus first line (``FIRST,SECOND,THIRD,…``): with ``on_error="raise"``
(the default) that is a :class:`~robomem.errors.FormatError` naming line 1; with
``on_error="skip"`` the line is skipped and counted in :attr:`MotionDataset.skipped`, so
nothing is dropped silently. :func:`load_libras` reads with ``on_error="skip"``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np
import numpy.typing as npt

from robomem._skips import SkipCounter, check_on_error
from robomem.errors import FormatError, SourceNotFoundError, UsageError

__all__ = [
    "MotionDataset",
    "load_articulary_word_recognition",
    "load_libras",
    "read_libras",
    "read_ts",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class MotionDataset:
    """Labelled series read from a file.

    Attributes
    ----------
    name : str
        The problem name (``@problemName``, or the file's stem).
    series : tuple of ndarray of shape (length, channels)
        float64, one per row of the file, in file order.
    labels : ndarray of shape (n_series,) of str
        The class label of each series as written in the file.
    classes : tuple of str
        The declared class labels (``@classLabel``), or the sorted distinct labels.
    sources : tuple of str
        The files read.
    skipped : mapping of str to (int, str)
        Lines skipped, by reason: ``(count, first location)``. Empty unless
        ``on_error="skip"`` was asked for and a line was malformed.
    """

    name: str
    series: tuple[FloatArray, ...]
    labels: npt.NDArray[np.str_]
    classes: tuple[str, ...]
    sources: tuple[str, ...]
    skipped: Mapping[str, tuple[int, str]] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.series)

    @property
    def n_skipped(self) -> int:
        """How many lines were skipped in all."""
        return sum(count for count, _ in self.skipped.values())

    def concat(self, other: MotionDataset) -> MotionDataset:
        """This dataset followed by ``other`` (e.g. TRAIN then TEST)."""
        counter = SkipCounter()
        counter.merge(self.skipped)
        counter.merge(other.skipped)
        classes = tuple(dict.fromkeys((*self.classes, *other.classes)))
        return MotionDataset(
            name=self.name,
            series=(*self.series, *other.series),
            labels=np.concatenate([self.labels, other.labels]),
            classes=classes,
            sources=(*self.sources, *other.sources),
            skipped=counter.as_dict(),
        )


def _open_lines(path: str | PathLike[str]) -> tuple[str, list[str]]:
    p = Path(path)
    if not p.is_file():
        raise SourceNotFoundError("no such file", source=str(p))
    # The published files are ASCII; latin-1 never fails, so a stray byte becomes a value
    # error on its line rather than a decode error for the whole file.
    return str(p), p.read_text(encoding="latin-1").splitlines()


def _floats(text: str, *, source: str, location: str, missing: bool) -> list[float]:
    values: list[float] = []
    for token in text.split(","):
        token = token.strip()
        if token == "?" and missing:  # noqa: S105 (the .ts missing-value marker)
            values.append(math.nan)
            continue
        try:
            value = float(token)
        except ValueError:
            raise FormatError(
                f"expected a number, got {token!r}", source=source, location=location
            ) from None
        if not math.isfinite(value):
            raise FormatError(
                f"expected a finite number, got {token!r}", source=source, location=location
            )
        values.append(value)
    return values


_BOOL = {"true": True, "false": False}


def read_ts(path: str | PathLike[str]) -> MotionDataset:
    """Read a UEA/UCR ``.ts`` file of labelled, possibly multivariate, series.

    Parameters
    ----------
    path : path-like
        The ``.ts`` file.

    Returns
    -------
    MotionDataset
        ``series[i]`` of shape ``(length_i, dimensions)``.

    Raises
    ------
    SourceNotFoundError
        No such file.
    FormatError
        A header is missing or malformed, a row has the wrong number of channels,
        channels of unequal length, a non-numeric value, or a label not declared in
        ``@classLabel``; the message names the file and line.
    """
    source, lines = _open_lines(path)
    header: dict[str, str] = {}
    data_start: int | None = None
    for number, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if not line.startswith("@"):
            raise FormatError(
                f"expected a header line (@tag value) before @data, got {line[:40]!r}",
                source=source,
                location=f"line {number}",
            )
        tag, _, value = line[1:].partition(" ")
        tag = tag.lower()
        if tag == "data":
            data_start = number
            break
        header[tag] = value.strip()
    if data_start is None:
        raise FormatError("no @data line", source=source)

    def flag(tag: str, default: bool) -> bool:
        if tag not in header:
            return default
        word = header[tag].split()[0].lower() if header[tag] else ""
        if word not in _BOOL:
            raise FormatError(f"@{tag} must be true or false, got {header[tag]!r}", source=source)
        return _BOOL[word]

    if flag("timestamps", False):
        raise FormatError(
            "time-stamped .ts data (@timeStamps true) is not supported", source=source
        )
    missing = flag("missing", False)
    labelled = flag("classlabel", False)
    classes = tuple(header.get("classlabel", "").split()[1:]) if labelled else ()
    if labelled and not classes:
        raise FormatError("@classLabel true lists no labels", source=source)
    dims: int | None = None
    if "dimensions" in header:
        try:
            dims = int(header["dimensions"])
        except ValueError:
            raise FormatError(
                f"@dimensions must be an integer, got {header['dimensions']!r}", source=source
            ) from None
    elif flag("univariate", False):
        dims = 1
    length: int | None = None
    if flag("equallength", False) and "serieslength" in header:
        try:
            length = int(header["serieslength"])
        except ValueError:
            raise FormatError(
                f"@seriesLength must be an integer, got {header['serieslength']!r}",
                source=source,
            ) from None

    series: list[FloatArray] = []
    labels: list[str] = []
    for number in range(data_start + 1, len(lines) + 1):
        line = lines[number - 1].strip()
        if not line or line.startswith("#"):
            continue
        location = f"line {number}"
        fields = line.split(":")
        if labelled:
            label = fields.pop().strip()
            if label not in classes:
                raise FormatError(
                    f"label {label!r} is not one of the declared @classLabel values",
                    source=source,
                    location=location,
                )
            labels.append(label)
        if dims is not None and len(fields) != dims:
            raise FormatError(
                f"expected {dims} channels separated by ':', got {len(fields)}",
                source=source,
                location=location,
            )
        channels = [_floats(f, source=source, location=location, missing=missing) for f in fields]
        lengths = {len(c) for c in channels}
        if len(lengths) != 1:
            raise FormatError(
                f"channels of unequal length {sorted(lengths)}", source=source, location=location
            )
        if length is not None and channels[0] and len(channels[0]) != length:
            raise FormatError(
                f"expected series length {length} (@seriesLength), got {len(channels[0])}",
                source=source,
                location=location,
            )
        series.append(np.array(channels, dtype=np.float64).T.copy())
    if not labelled:
        labels = [""] * len(series)
    return MotionDataset(
        name=header.get("problemname", Path(source).stem),
        series=tuple(series),
        labels=np.array(labels, dtype=np.str_),
        classes=classes,
        sources=(source,),
    )


LIBRAS_POINTS = 45


def read_libras(path: str | PathLike[str], *, on_error: str = "raise") -> MotionDataset:
    """Read the UCI LIBRAS Movement file (``movement_libras.data``).

    Parameters
    ----------
    path : path-like
        The CSV file: 90 coordinates ``x1, y1, …, x45, y45`` and a class label a row.
    on_error : {"raise", "skip"}
        What to do with a malformed row: raise :class:`~robomem.errors.FormatError`
        naming the line, or skip it and count it in :attr:`MotionDataset.skipped`.
        The shared copy's first line is such a row (a bogus header).

    Returns
    -------
    MotionDataset
        ``series[i]`` of shape ``(45, 2)``, labels ``"1"`` … ``"15"``.
    """
    check_on_error(on_error)
    source, lines = _open_lines(path)
    series: list[FloatArray] = []
    labels: list[str] = []
    skipped = SkipCounter()
    for number, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        location = f"line {number}"
        try:
            fields = line.split(",")
            if len(fields) != 2 * LIBRAS_POINTS + 1:
                raise FormatError(
                    f"expected {2 * LIBRAS_POINTS + 1} comma-separated fields, got {len(fields)}",
                    source=source,
                    location=location,
                )
            values = _floats(",".join(fields[:-1]), source=source, location=location, missing=False)
            label = fields[-1].strip()
            if not label.isdigit():
                raise FormatError(
                    f"expected an integer class label, got {label!r}",
                    source=source,
                    location=location,
                )
        except FormatError:
            if on_error == "raise":
                raise
            skipped.add("malformed row", location)
            continue
        series.append(np.array(values, dtype=np.float64).reshape(LIBRAS_POINTS, 2))
        labels.append(str(int(label)))
    return MotionDataset(
        name="Libras",
        series=tuple(series),
        labels=np.array(labels, dtype=np.str_),
        classes=tuple(sorted(set(labels), key=int)),
        sources=(source,),
        skipped=skipped.as_dict(),
    )


def load_articulary_word_recognition(
    folder: str | PathLike[str], *, split: str = "all"
) -> MotionDataset:
    """ArticularyWordRecognition from ``folder`` (which holds ``…_TRAIN.ts``, ``…_TEST.ts``).

    ``split`` is ``"train"``, ``"test"`` or ``"all"`` (TRAIN then TEST: 575 series of
    shape (144, 9), 25 classes).
    """
    root = Path(folder)
    parts = {"train": ["TRAIN"], "test": ["TEST"], "all": ["TRAIN", "TEST"]}
    if split not in parts:
        raise UsageError(f"split must be 'train', 'test' or 'all', got {split!r}")
    datasets = [read_ts(root / f"ArticularyWordRecognition_{p}.ts") for p in parts[split]]
    out = datasets[0]
    for more in datasets[1:]:
        out = out.concat(more)
    return out


def load_libras(folder: str | PathLike[str]) -> MotionDataset:
    """LIBRAS Movement from ``folder/movement_libras.data``, skipping malformed rows.

    The shared copy's bogus first line is skipped and reported in ``skipped``
    (``{"malformed row": (1, "line 1")}``); 360 series of shape (45, 2), 15 classes.
    """
    return read_libras(Path(folder) / "movement_libras.data", on_error="skip")
