"""The logs of a sample experiment as text: the tf.json lines and the task log's OWL.

Logging follows CRAM's logger: the motion is sampled at 50 Hz; every tick at which some
frames moved gives one /tf document with the transforms of the frames that changed, and
once a second the tick's document instead holds every dynamic frame (the logger's
complete dump), so each stamp appears at most once per edge. Stamps are integer
milliseconds (``{"$date": ms}``); ``__recorded`` is the stamp plus a few milliseconds.
"""

from __future__ import annotations

import gzip
import io
import json
import math
import random
from typing import Any

from robomem.io.writers import OWL_HEADER as _OWL_HEADER
from robomem.samples.pr2 import _JOINTS, _Joint, _joint_value, _transform
from robomem.samples.tasktree import _Failure, _Node
from robomem.samples.timeline import Config, _Timeline
from robomem.samples.truth import (
    DUMP_EVERY_MS,
    FAILURE_CLASS,
    FAILURE_LABEL,
    HOST,
    TICK_MS,
)


def _tf_entry(joint: _Joint, value: Config, seq: int, stamp_ms: int) -> dict[str, Any]:
    (tx, ty, tz), (qx, qy, qz, qw) = _transform(joint, value)
    return {
        "header": {"seq": seq, "stamp": {"$date": stamp_ms}, "frame_id": "/" + joint.parent},
        "child_frame_id": "/" + joint.child,
        "transform": {
            "translation": {"x": tx, "y": ty, "z": tz},
            "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
        },
    }


class _ObjectIds:
    """Mongo ObjectIds: 4 bytes of seconds, 5 bytes of process identity, 3 of counter."""

    def __init__(self, rng: random.Random) -> None:
        self._process = "".join(f"{int(rng.random() * 256):02x}" for _ in range(5))
        self._counter = int(rng.random() * 0x7FFFFF)

    def next(self, recorded_ms: int) -> str:
        self._counter = (self._counter + 1) & 0xFFFFFF
        return f"{recorded_ms // 1000:08x}{self._process}{self._counter:06x}"


def _tf_lines(
    rng: random.Random, timeline: _Timeline, start_ms: int, end_ms: int
) -> tuple[list[str], list[int]]:
    """The tf.json lines and the stamps of the /tf documents."""
    oids = _ObjectIds(rng)
    lines: list[str] = []
    stamps: list[int] = []

    def document(transforms: list[dict[str, Any]], stamp_ms: int, topic: str) -> str:
        recorded = stamp_ms + 1 + int(rng.random() * 4)
        doc = {
            "_id": {"$oid": oids.next(recorded)},
            "transforms": transforms,
            "__recorded": {"$date": recorded},
            "__topic": topic,
            "__host": HOST,
        }
        return json.dumps(doc, separators=(",", ":"))

    static = [joint for joint in _JOINTS if joint.kind == "fixed"]
    dynamic = [joint for joint in _JOINTS if joint.kind != "fixed"]
    lines.append(document([_tf_entry(j, (), 0, start_ms) for j in static], start_ms, "/tf_static"))
    last: dict[str, Config] = {}
    seq = 0
    for ms in range(start_ms, end_ms + 1, TICK_MS):
        state = timeline.joints((ms - start_ms) / 1000.0)
        dump = (ms - start_ms) % DUMP_EVERY_MS == 0
        moved = []
        for joint in dynamic:
            value = _joint_value(joint, state)
            if dump or last.get(joint.child) != value:
                moved.append(joint)
                last[joint.child] = value
        if not moved:
            continue
        entries = [_tf_entry(j, _joint_value(j, state), seq, ms) for j in moved]
        lines.append(document(entries, ms, "/tf"))
        stamps.append(ms)
        seq += 1
    return lines, stamps


def _gzip(data: bytes) -> bytes:
    buffer = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buffer, compresslevel=9, mtime=0) as out:
        out.write(data)
    return buffer.getvalue()


_OWL_PROPERTIES = (
    "startTime",
    "endTime",
    "previousAction",
    "nextAction",
    "subAction",
    "objectActedOn",
    "eventFailure",
    "caughtFailure",
    "designator",
    "taskContext",
    "goalLocation",
    "putdownLocation",
    "voluntaryMovementDetails",
    "failureHandlingClauses",
)
_OWL_CLASSES = (
    "WithFailureHandling",
    "ArmMovement",
    "PerformOnProcessModule",
    "BaseMovement",
    "CRAMAction",
    "TimePoint",
)


def _owl_text(top: _Node, designators: list[str], failures: list[_Failure], start_ms: int) -> str:
    epoch = start_ms / 1000.0
    timepoints: list[int] = []
    seen: set[int] = set()

    def timepoint(second: int) -> str:
        if second not in seen:
            seen.add(second)
            timepoints.append(second)
        return f"&log;timepoint_{second}"

    out = [_OWL_HEADER, "    <!-- Property Definitions -->\n"]
    out += [f'    <owl:ObjectProperty rdf:about="&knowrob;{name}"/>\n' for name in _OWL_PROPERTIES]
    out.append("    <!-- Class Definitions -->\n")
    out += [f'    <owl:Class rdf:about="&knowrob;{name}"/>\n' for name in _OWL_CLASSES]
    out.append("    <!-- Event Individuals -->\n")
    for node in top.post_order():
        t0, t1 = node.span()
        lines = [
            f'    <owl:namedIndividual rdf:about="&log;{node.id}">',
            f'        <rdf:type rdf:resource="&knowrob;{node.type}"/>',
            f'        <knowrob:taskContext rdf:datatype="&xsd;string">{node.context}'
            "</knowrob:taskContext>",
            f'        <knowrob:startTime rdf:resource="{timepoint(math.floor(epoch + t0))}"/>',
            f'        <knowrob:endTime rdf:resource="{timepoint(math.ceil(epoch + t1))}"/>',
        ]
        lines += [
            f'        <knowrob:subAction rdf:resource="&log;{child.id}"/>'
            for child in node.children
        ]
        if node.parent is not None:
            siblings = node.parent.children
            position = siblings.index(node)
            if position > 0:
                previous = siblings[position - 1].id
                lines.append(f'        <knowrob:previousAction rdf:resource="&log;{previous}"/>')
            if position + 1 < len(siblings):
                following = siblings[position + 1].id
                lines.append(f'        <knowrob:nextAction rdf:resource="&log;{following}"/>')
        lines += [
            f'        <knowrob:objectActedOn rdf:resource="&log;{obj}"/>' for obj in node.objects
        ]
        lines += [
            f'        <knowrob:{prop} rdf:resource="&log;{res}"/>' for prop, res in node.extra
        ]
        lines += [
            f'        <knowrob:eventFailure rdf:resource="&log;{f.id}"/>' for f in node.raised
        ]
        lines += [
            f'        <knowrob:caughtFailure rdf:resource="&log;{f.id}"/>' for f in node.caught
        ]
        lines.append("    </owl:namedIndividual>\n")
        out.append("\n".join(lines) + "\n")
    out.append("    <!-- Designator Individuals -->\n")
    for name in designators:
        out.append(
            f'    <owl:namedIndividual rdf:about="&log;{name}">\n'
            '        <rdf:type rdf:resource="&knowrob;CRAMDesignator"/>\n'
            "    </owl:namedIndividual>\n\n"
        )
    out.append("    <!-- Failure Individuals -->\n")
    for failure in failures:
        at = timepoint(math.floor(epoch + failure.at))
        out.append(
            f'    <owl:namedIndividual rdf:about="&log;{failure.id}">\n'
            f'        <rdf:type rdf:resource="&knowrob;{FAILURE_CLASS}"/>\n'
            f'        <rdfs:label rdf:datatype="&xsd;string">{FAILURE_LABEL}</rdfs:label>\n'
            f'        <knowrob:startTime rdf:resource="{at}"/>\n'
            "    </owl:namedIndividual>\n\n"
        )
    out.append("    <!-- Timepoint Individuals -->\n")
    for second in timepoints:
        out.append(
            f'    <owl:NamedIndividual rdf:about="&log;timepoint_{second}">\n'
            '        <rdf:type rdf:resource="&knowrob;TimePoint"/>\n'
            "    </owl:NamedIndividual>\n\n"
        )
    out.append("</rdf:RDF>\n")
    return "\n".join(part.rstrip("\n") + "\n" for part in out)
