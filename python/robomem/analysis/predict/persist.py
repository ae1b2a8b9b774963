"""The model file read back: :func:`from_dict` and :func:`load`, validating every element.

The file is JSON only, never pickle (``docs/prediction.md``, "Model file"); it is written
by :meth:`OutcomeModel.save <robomem.analysis.predict.OutcomeModel.save>` from
:meth:`~robomem.analysis.predict.OutcomeModel.to_dict` (each part's ``to_dict`` lives with
its type). Errors name the JSON path of what they reject (``$.tree.threshold[3]``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robomem.analysis.predict.clusters import ClusterSummary
from robomem.analysis.predict.features import (
    _ONE_HOT,
    _POSE_COLUMNS,
    _START_COLUMNS,
    FEATURE_GROUPS,
    Column,
)
from robomem.analysis.predict.model import MODEL_FORMAT, MODEL_VERSION, OutcomeModel
from robomem.analysis.predict.scores import CrossValidation, Evaluation
from robomem.analysis.predict.tree import _LEAF_FEATURE, _NO_CHILD, TreeArrays
from robomem.errors import FormatError, RecordError, SourceNotFoundError


class _Reader:
    """Validation helpers that name the JSON path of what they reject."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, message: str) -> RecordError:
        return RecordError(message, source=self.source, location=where)

    def obj(
        self, value: Any, where: str, keys: Sequence[str], optional: Sequence[str] = ()
    ) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a JSON object, got {type(value).__name__}")
        for key in keys:
            if key not in value:
                raise self.fail(where, f"missing key {key!r}")
        unknown = sorted(set(value) - set(keys) - set(optional))
        if unknown:
            raise self.fail(where, f"unknown keys {unknown}")
        return value

    def text(self, value: Any, where: str, *, empty: bool = True) -> str:
        if not isinstance(value, str) or (not empty and not value):
            raise self.fail(
                where, f"expected a{'' if empty else ' non-empty'} string, got {value!r:.60}"
            )
        return value

    def maybe_text(self, value: Any, where: str) -> str | None:
        return None if value is None else self.text(value, where)

    def integer(self, value: Any, where: str, least: int | None = None) -> int:
        if type(value) is not int:
            raise self.fail(where, f"expected an integer, got {value!r:.60}")
        if least is not None and value < least:
            raise self.fail(where, f"expected an integer >= {least}, got {value}")
        return value

    def number(self, value: Any, where: str) -> float:
        if type(value) not in (int, float) or not math.isfinite(value):
            raise self.fail(where, f"expected a finite number, got {value!r:.60}")
        return float(value)

    def unit(self, value: Any, where: str) -> float:
        out = self.number(value, where)
        if not 0.0 <= out <= 1.0:
            raise self.fail(where, f"expected a number in [0, 1], got {out}")
        return out

    def array(self, value: Any, where: str, n: int | None = None) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(where, f"expected an array, got {type(value).__name__}")
        if n is not None and len(value) != n:
            raise self.fail(where, f"expected {n} elements, got {len(value)}")
        return value

    def counts(self, value: Any, where: str) -> dict[str, int]:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a JSON object, got {type(value).__name__}")
        return {self.text(k, where): self.integer(v, f"{where}.{k}", 0) for k, v in value.items()}


def _read_tree(r: _Reader, data: Any, n_columns: int) -> TreeArrays:
    at = "$.tree"
    keys = ("feature", "threshold", "left", "right", "value", "n_samples", "n_succeeded")
    d = r.obj(data, at, keys)
    feature = r.array(d["feature"], f"{at}.feature")
    n = len(feature)
    if n < 1:
        raise r.fail(f"{at}.feature", "expected at least one node")
    lists = {k: r.array(d[k], f"{at}.{k}", n) for k in keys}
    f = [r.integer(v, f"{at}.feature[{i}]") for i, v in enumerate(lists["feature"])]
    t = [r.number(v, f"{at}.threshold[{i}]") for i, v in enumerate(lists["threshold"])]
    left = [r.integer(v, f"{at}.left[{i}]") for i, v in enumerate(lists["left"])]
    right = [r.integer(v, f"{at}.right[{i}]") for i, v in enumerate(lists["right"])]
    value = []
    for i, row in enumerate(lists["value"]):
        pair = r.array(row, f"{at}.value[{i}]", 2)
        a, b = (r.number(v, f"{at}.value[{i}][{j}]") for j, v in enumerate(pair))
        if a < 0 or b < 0:
            raise r.fail(f"{at}.value[{i}]", f"expected numbers >= 0, got {pair}")
        value.append([a, b])
    ns = [r.integer(v, f"{at}.n_samples[{i}]", 1) for i, v in enumerate(lists["n_samples"])]
    nk = [r.integer(v, f"{at}.n_succeeded[{i}]", 0) for i, v in enumerate(lists["n_succeeded"])]
    parents = [0] * n
    for i in range(n):
        if nk[i] > ns[i]:
            raise r.fail(f"{at}.n_succeeded[{i}]", f"{nk[i]} is more than n_samples {ns[i]}")
        if (left[i] == _NO_CHILD) != (right[i] == _NO_CHILD):
            raise r.fail(f"{at}.left[{i}]", "a node has both children or none")
        if left[i] == _NO_CHILD:
            if f[i] != _LEAF_FEATURE:
                raise r.fail(
                    f"{at}.feature[{i}]", f"a leaf's feature is {_LEAF_FEATURE}, got {f[i]}"
                )
            continue
        if not 0 <= f[i] < n_columns:
            raise r.fail(
                f"{at}.feature[{i}]", f"expected a column index in [0, {n_columns}), got {f[i]}"
            )
        for name, child in (("left", left[i]), ("right", right[i])):
            if not i < child < n:
                raise r.fail(
                    f"{at}.{name}[{i}]", f"expected a node index in ({i}, {n}), got {child}"
                )
            parents[child] += 1
    for i in range(1, n):
        if parents[i] != 1:
            raise r.fail(f"{at}", f"node {i} has {parents[i]} parents; a tree node has one")
    return TreeArrays(
        feature=np.array(f, dtype=np.int64),
        threshold=np.array(t, dtype=np.float64),
        left=np.array(left, dtype=np.int64),
        right=np.array(right, dtype=np.int64),
        value=np.array(value, dtype=np.float64).reshape(n, 2),
        n_samples=np.array(ns, dtype=np.int64),
        n_succeeded=np.array(nk, dtype=np.int64),
    )


def _read_columns(r: _Reader, data: Any) -> list[Column]:
    out: list[Column] = []
    for i, item in enumerate(r.array(data, "$.columns")):
        at = f"$.columns[{i}]"
        d = r.obj(item, at, ("name", "group", "value"))
        group = r.text(d["group"], f"{at}.group")
        if group not in FEATURE_GROUPS:
            raise r.fail(
                f"{at}.group", f"expected one of {', '.join(FEATURE_GROUPS)}, got {group!r}"
            )
        name = r.text(d["name"], f"{at}.name")
        value = r.maybe_text(d["value"], f"{at}.value")
        if group in _ONE_HOT:
            if not value:
                raise r.fail(f"{at}.value", "a one-hot column needs its value")
            expected = f"{_ONE_HOT[group]}={value}"
        else:
            names = _POSE_COLUMNS if group == "object_pose" else _START_COLUMNS
            if name not in names or value is not None:
                raise r.fail(
                    f"{at}.name",
                    f"expected one of {', '.join(names)} with value null, got {name!r}",
                )
            expected = name
        if name != expected:
            raise r.fail(f"{at}.name", f"expected {expected!r}, got {name!r}")
        out.append(Column(name, group, value))
    seen = [c.name for c in out]
    if len(set(seen)) != len(seen):
        raise r.fail("$.columns", "a column name appears twice")
    return out


def _read_clusters(r: _Reader, data: Any) -> list[ClusterSummary]:
    out: list[ClusterSummary] = []
    keys = (
        "label", "members", "successes", "low", "high", "description", "positions",
        "orientations", "radius",
    )  # fmt: skip
    for i, item in enumerate(r.array(data, "$.clusters")):
        at = f"$.clusters[{i}]"
        d = r.obj(item, at, keys)
        label = r.text(d["label"], f"{at}.label", empty=False)
        members = r.integer(d["members"], f"{at}.members", 1)
        successes = r.integer(d["successes"], f"{at}.successes", 0)
        if successes > members:
            raise r.fail(f"{at}.successes", f"{successes} is more than members {members}")
        low, high = r.unit(d["low"], f"{at}.low"), r.unit(d["high"], f"{at}.high")
        if low > high:
            raise r.fail(f"{at}.low", f"low {low} is above high {high}")
        positions = None
        if d["positions"] is not None:
            rows = r.array(d["positions"], f"{at}.positions")
            if not rows:
                raise r.fail(f"{at}.positions", "expected at least one point")
            points = []
            for j, row in enumerate(rows):
                xyz = r.array(row, f"{at}.positions[{j}]", 3)
                points.append([r.number(v, f"{at}.positions[{j}][{k}]") for k, v in enumerate(xyz)])
            positions = np.array(points, dtype=np.float64)
        orientations = None
        if d["orientations"] is not None:
            if positions is None:
                raise r.fail(f"{at}.orientations", "orientations without positions")
            rows = r.array(d["orientations"], f"{at}.orientations", len(positions))
            quats = []
            for j, row in enumerate(rows):
                xyzw = r.array(row, f"{at}.orientations[{j}]", 4)
                q = [r.number(v, f"{at}.orientations[{j}][{k}]") for k, v in enumerate(xyzw)]
                if abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 1e-6:
                    raise r.fail(f"{at}.orientations[{j}]", f"expected a unit quaternion, got {q}")
                quats.append(q)
            orientations = np.array(quats, dtype=np.float64)
        radius = r.number(d["radius"], f"{at}.radius")
        if radius < 0:
            raise r.fail(f"{at}.radius", f"expected a number >= 0, got {radius}")
        out.append(
            ClusterSummary(
                label,
                members,
                successes,
                low,
                high,
                r.text(d["description"], f"{at}.description"),
                positions,
                orientations,
                radius,
            )
        )
    labels = [c.label for c in out]
    if len(set(labels)) != len(labels):
        raise r.fail("$.clusters", "a cluster label appears twice")
    return out


def _read_cv(r: _Reader, data: Any) -> CrossValidation | None:
    if data is None:
        return None
    at = "$.cross_validation"
    lists = (
        "tree", "baseline", "tree_balanced", "baseline_balanced", "tree_brier", "baseline_brier",
    )  # fmt: skip
    means = (
        "accuracy", "baseline_accuracy", "balanced_accuracy", "baseline_balanced_accuracy",
        "brier", "baseline_brier_score",
    )  # fmt: skip
    d = r.obj(data, at, ("folds", *lists), means)
    folds = r.integer(d["folds"], f"{at}.folds", 2)
    values = {
        k: tuple(
            r.unit(v, f"{at}.{k}[{i}]") for i, v in enumerate(r.array(d[k], f"{at}.{k}", folds))
        )
        for k in lists
    }
    return CrossValidation(folds, *(values[k] for k in lists))


def _read_evaluation(r: _Reader, data: Any) -> Evaluation | None:
    if data is None:
        return None
    at = "$.held_out"
    keys = (
        "n", "accuracy", "baseline", "balanced_accuracy", "baseline_balanced", "brier",
        "baseline_brier", "ids", "p_success", "succeeded", "excluded", "notes",
    )  # fmt: skip
    d = r.obj(data, at, keys)
    n = r.integer(d["n"], f"{at}.n", 1)
    ids = tuple(
        r.text(v, f"{at}.ids[{i}]") for i, v in enumerate(r.array(d["ids"], f"{at}.ids", n))
    )
    p = tuple(
        r.unit(v, f"{at}.p_success[{i}]")
        for i, v in enumerate(r.array(d["p_success"], f"{at}.p_success", n))
    )
    ok = []
    for i, v in enumerate(r.array(d["succeeded"], f"{at}.succeeded", n)):
        if not isinstance(v, bool):
            raise r.fail(f"{at}.succeeded[{i}]", f"expected true or false, got {v!r:.60}")
        ok.append(v)
    return Evaluation(
        n,
        r.unit(d["accuracy"], f"{at}.accuracy"),
        r.unit(d["baseline"], f"{at}.baseline"),
        r.unit(d["balanced_accuracy"], f"{at}.balanced_accuracy"),
        r.unit(d["baseline_balanced"], f"{at}.baseline_balanced"),
        r.unit(d["brier"], f"{at}.brier"),
        r.unit(d["baseline_brier"], f"{at}.baseline_brier"),
        ids,
        p,
        tuple(ok),
        r.counts(d["excluded"], f"{at}.excluded"),
        r.counts(d["notes"], f"{at}.notes"),
    )


def from_dict(data: Any, *, source: str = "") -> OutcomeModel:
    """The model that :meth:`OutcomeModel.to_dict` made ``data`` from, validated.

    Raises
    ------
    RecordError
        A missing or unknown key, a value of the wrong type, a tree that is not a
        tree, a column or cluster that does not fit; ``location`` is the JSON path.
    FormatError
        Not a robomem outcome model, or a version this robomem does not read.
    """
    r = _Reader(source)
    if not isinstance(data, dict):
        raise FormatError(
            f"expected a JSON object (a robomem outcome model), got {type(data).__name__}",
            source=source or None,
        )
    if data.get("format") != MODEL_FORMAT:
        raise FormatError(
            f"not a robomem outcome model: format is {data.get('format')!r}, expected "
            f"{MODEL_FORMAT!r}",
            source=source or None,
            location="$.format",
        )
    if data.get("version") != MODEL_VERSION:
        raise FormatError(
            f"outcome model version {data.get('version')!r}; this robomem reads version "
            f"{MODEL_VERSION}",
            source=source or None,
            location="$.version",
        )
    keys = (
        "format", "version", "task", "frame", "reference", "columns", "groups", "unused",
        "tree", "clusters", "min_reach", "shape", "orientation_scale", "training", "params",
        "cross_validation",
        "cv_skipped", "held_out",
    )  # fmt: skip
    d = r.obj(data, "$", keys, ("rules",))
    columns = _read_columns(r, d["columns"])
    groups = [r.text(g, f"$.groups[{i}]") for i, g in enumerate(r.array(d["groups"], "$.groups"))]
    for i, g in enumerate(groups):
        if g not in FEATURE_GROUPS:
            raise r.fail(
                f"$.groups[{i}]", f"expected one of {', '.join(FEATURE_GROUPS)}, got {g!r}"
            )
    for i, c in enumerate(columns):
        if c.group not in groups:
            raise r.fail(f"$.columns[{i}].group", f"group {c.group!r} is not in $.groups")
    unused = d["unused"]
    if not isinstance(unused, dict):
        raise r.fail("$.unused", f"expected a JSON object, got {type(unused).__name__}")
    unused = {r.text(k, "$.unused"): r.text(v, f"$.unused.{k}") for k, v in unused.items()}
    tree = _read_tree(r, d["tree"], len(columns))
    clusters = _read_clusters(r, d["clusters"])
    labels = {c.label for c in clusters}
    for i, c in enumerate(columns):
        if c.group == "approach" and c.value not in labels:
            raise r.fail(
                f"$.columns[{i}].value", f"approach {c.value!r} is not a cluster in $.clusters"
            )
    min_reach = r.number(d["min_reach"], "$.min_reach")
    if min_reach < 0:
        raise r.fail("$.min_reach", f"expected a number >= 0, got {min_reach}")
    shape = r.text(d["shape"], "$.shape")
    if shape not in ("pose", "positions"):
        raise r.fail("$.shape", f"expected 'pose' or 'positions', got {shape!r}")
    scale = r.number(d["orientation_scale"], "$.orientation_scale")
    if scale <= 0:
        raise r.fail("$.orientation_scale", f"expected a number > 0, got {scale}")
    if shape == "pose":
        for i, summary in enumerate(clusters):
            if summary.positions is not None and summary.orientations is None:
                raise r.fail(f"$.clusters[{i}].orientations", "a pose model needs orientations")
    training = r.obj(d["training"], "$.training", ("episodes", "succeeded", "failed", "excluded"))
    n = r.integer(training["episodes"], "$.training.episodes", 1)
    ok = r.integer(training["succeeded"], "$.training.succeeded", 0)
    bad = r.integer(training["failed"], "$.training.failed", 0)
    if ok + bad != n:
        raise r.fail("$.training", f"succeeded {ok} + failed {bad} is not episodes {n}")
    if int(tree.n_samples[0]) != n:
        raise r.fail("$.tree.n_samples[0]", f"the root holds {tree.n_samples[0]}, not {n}")
    excluded = r.counts(training["excluded"], "$.training.excluded")
    params = d["params"]
    if not isinstance(params, dict):
        raise r.fail("$.params", f"expected a JSON object, got {type(params).__name__}")
    return OutcomeModel(
        task=r.text(d["task"], "$.task"),
        frame=r.text(d["frame"], "$.frame"),
        reference=r.text(d["reference"], "$.reference"),
        columns=tuple(columns),
        groups=tuple(groups),
        unused=unused,
        tree=tree,
        clusters=tuple(clusters),
        min_reach=min_reach,
        shape=shape,
        orientation_scale=scale,
        training={"episodes": n, "succeeded": ok, "failed": bad, "excluded": excluded},
        params=dict(params),
        cross_validation=_read_cv(r, d["cross_validation"]),
        cv_skipped=r.maybe_text(d["cv_skipped"], "$.cv_skipped"),
        held_out=_read_evaluation(r, d["held_out"]),
    )


def load(path: str | os.PathLike[str]) -> OutcomeModel:
    """Read a model file written by :meth:`OutcomeModel.save`, validating everything.

    Raises
    ------
    SourceNotFoundError
        No such file.
    FormatError
        Not JSON, or not a robomem outcome model of a version this robomem reads.
    RecordError
        An invalid element, named by its JSON path (e.g. ``$.tree.threshold[3]``).
    """
    file = Path(path)
    source = str(path)
    if not file.is_file():
        raise SourceNotFoundError("no such model file", source=source)
    try:
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(f"not UTF-8 text ({exc.reason})", source=source) from None

    def no_constants(name: str) -> Any:
        raise FormatError(f"{name} is not a JSON number", source=source)

    try:
        data = json.loads(text, parse_constant=no_constants)
    except json.JSONDecodeError as exc:
        raise FormatError(
            f"not JSON: {exc.msg}", source=source, location=f"line {exc.lineno} column {exc.colno}"
        ) from None
    return from_dict(data, source=source)
