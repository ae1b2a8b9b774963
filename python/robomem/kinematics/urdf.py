"""The URDF file read as data: its links, the tree of its joints, a joint as a :class:`Joint`.

Only ``<link>`` and ``<joint>`` elements are looked at (lxml, no entities, no network);
every error names the file and the element (:meth:`SerialChain.from_urdf` has the list).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import cast

from lxml import etree

from robomem.errors import FormatError, InputError, SourceNotFoundError
from robomem.kinematics.joint import _KINDS, Joint, JointKind


def _line(element: etree._Element) -> int | None:
    # lxml-stubs leave sourceline untyped.
    return cast("int | None", element.sourceline)


def _where(element: etree._Element) -> str:
    """``line 12, <joint name="x">``: where an element is, for messages."""
    tag = element.tag if isinstance(element.tag, str) else "?"
    name = element.get("name")
    described = f'<{tag} name="{name}">' if name is not None else f"<{tag}>"
    line = _line(element)
    return f"line {line}, {described}" if line else described


def _attribute(element: etree._Element, name: str, source: str) -> str:
    value = element.get(name)
    if value is None or not value.strip():
        raise FormatError(
            f"<{element.tag}> has no {name!r} attribute", source=source, location=_where(element)
        )
    return value.strip()


def _link_of(joint: etree._Element, role: str, source: str) -> str:
    """The ``link`` of a joint's ``<parent>`` or ``<child>`` element."""
    element = joint.find(role)
    value = None if element is None else element.get("link")
    if value is None or not value.strip():
        raise FormatError(
            f'the joint has no <{role} link="..."/>', source=source, location=_where(joint)
        )
    return value.strip()


def _floats(
    element: etree._Element | None,
    name: str,
    default: tuple[float, float, float],
    joint: etree._Element,
    source: str,
) -> tuple[float, float, float]:
    if element is None:
        return default
    text = element.get(name)
    if text is None:
        return default
    parts = text.split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise FormatError(
            f"<{element.tag} {name}> must be 3 finite numbers, got {text!r}",
            source=source,
            location=_where(joint),
        )
    return values[0], values[1], values[2]


def _limit(element: etree._Element, name: str, joint: etree._Element, source: str) -> float:
    text = element.get(name)
    if text is None:
        return 0.0  # the URDF default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise FormatError(
            f"<limit {name}> must be a finite number, got {text!r}",
            source=source,
            location=_where(joint),
        )
    return value


def _joint(element: etree._Element, source: str) -> Joint:
    """The :class:`Joint` of a ``<joint>`` element on the chain."""
    name = element.get("name", "")
    kind = element.get("type", "")
    where = _where(element)
    if kind not in _KINDS:
        raise FormatError(
            f"joint type {kind!r} is not supported on a serial chain "
            f"(supported: {', '.join(_KINDS)})",
            source=source,
            location=where,
        )
    if element.find("mimic") is not None:
        raise FormatError(
            "mimic joints are not supported on a serial chain", source=source, location=where
        )
    origin = element.find("origin")
    xyz = _floats(origin, "xyz", (0.0, 0.0, 0.0), element, source)
    rpy = _floats(origin, "rpy", (0.0, 0.0, 0.0), element, source)
    axis = _floats(element.find("axis"), "xyz", (1.0, 0.0, 0.0), element, source)
    lower = upper = 0.0
    if kind != "fixed" and math.sqrt(sum(a * a for a in axis)) < 1e-9:
        raise FormatError(
            f"the axis of a {kind} joint must not be zero, got {axis}",
            source=source,
            location=where,
        )
    if kind in ("revolute", "prismatic"):
        limit = element.find("limit")
        if limit is None:
            raise FormatError(
                f"a {kind} joint needs a <limit> element", source=source, location=where
            )
        lower = _limit(limit, "lower", element, source)
        upper = _limit(limit, "upper", element, source)
        if lower > upper:
            raise FormatError(
                f"<limit> lower {lower} is above upper {upper}", source=source, location=where
            )
    return Joint(name, cast(JointKind, kind), xyz, rpy, axis, lower, upper)


@dataclass
class _Urdf:
    links: set[str]
    parent_joint: dict[str, etree._Element]
    """Child link → the joint above it."""

    @classmethod
    def parse(cls, file: Path) -> _Urdf:
        source = str(file)
        if not file.exists():
            raise SourceNotFoundError("no such file", source=source)
        if not file.is_file():
            raise InputError("not a file", source=source)
        parser = etree.XMLParser(
            resolve_entities=False,
            no_network=True,
            load_dtd=False,
            huge_tree=False,
            remove_comments=True,
            remove_pis=True,
        )
        try:
            root = etree.parse(source, parser).getroot()
        except etree.XMLSyntaxError as err:
            line = err.lineno if err.lineno else None
            message = err.msg if getattr(err, "msg", None) else str(err)
            raise FormatError(
                f"malformed XML: {message}",
                source=source,
                location=f"line {line}" if line else None,
            ) from None
        except OSError as err:
            raise InputError(f"cannot read: {err}", source=source) from None
        if root.tag != "robot":
            raise FormatError(
                f"expected a URDF <robot> root element, found <{root.tag}>",
                source=source,
                location=_where(root),
            )
        links: set[str] = set()
        for link in root.iterfind("link"):
            links.add(_attribute(link, "name", source))
        parent_joint: dict[str, etree._Element] = {}
        names: set[str] = set()
        for joint in root.iterfind("joint"):
            name = _attribute(joint, "name", source)
            if name in names:
                raise FormatError(
                    f"a second joint named {name!r}", source=source, location=_where(joint)
                )
            names.add(name)
            parent = _link_of(joint, "parent", source)
            child = _link_of(joint, "child", source)
            for role, link_name in (("parent", parent), ("child", child)):
                if link_name not in links:
                    raise FormatError(
                        f"the {role} link {link_name!r} is not defined by a <link>",
                        source=source,
                        location=_where(joint),
                    )
            if child in parent_joint:
                first = parent_joint[child].get("name")
                raise FormatError(
                    f"link {child!r} is the child of two joints ({first!r} and {name!r}): "
                    "the links do not form a tree",
                    source=source,
                    location=_where(joint),
                )
            parent_joint[child] = joint
        return cls(links, parent_joint)
