"""A URDF prepared for collision checks: visuals dropped, collision meshes found (the
URDF's folder, then mesh_dirs; package:// and file:// names) and made absolute; the
tree of links, the links with collision geometry and the joint limits read on the way."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from lxml import etree

from robomem.errors import FormatError, SourceNotFoundError


@dataclass(frozen=True)
class _Tree:
    parent: dict[str, tuple[str, str, str]]
    """child link → (parent link, joint name, joint type)."""
    geometry: frozenset[str]
    """Links with collision geometry."""
    limits: dict[str, tuple[float, float]]
    """Movable joint → (lower, upper)."""


def _prepare_urdf(urdf: Path, mesh_dirs: Sequence[Path], out: Path) -> _Tree:
    """Write ``urdf`` to ``out`` with visuals dropped and collision meshes made absolute."""
    source = str(urdf)
    try:
        parser = etree.XMLParser(
            resolve_entities=False,
            no_network=True,
            load_dtd=False,
            huge_tree=False,
            remove_comments=True,
            remove_pis=True,
        )
        root = etree.parse(source, parser).getroot()
    except (etree.XMLSyntaxError, OSError) as err:
        raise FormatError(f"cannot read the URDF: {err}", source=source) from None
    geometry: set[str] = set()
    for link in root.iterfind("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        collisions = link.findall("collision")
        if collisions:
            geometry.add(str(link.get("name")))
        for mesh in link.iterfind("collision/geometry/mesh"):
            name = str(mesh.get("filename") or "")
            mesh.set("filename", str(_find_mesh(name, urdf, mesh_dirs, str(link.get("name")))))
    parent: dict[str, tuple[str, str, str]] = {}
    limits: dict[str, tuple[float, float]] = {}
    for joint in root.iterfind("joint"):
        p, c = joint.find("parent"), joint.find("child")
        if p is None or c is None:
            continue  # SerialChain.from_urdf has rejected what matters on the chain
        kind = str(joint.get("type"))
        name = str(joint.get("name"))
        parent[str(c.get("link"))] = (str(p.get("link")), name, kind)
        limit = joint.find("limit")
        if kind in ("revolute", "prismatic") and limit is not None:
            try:
                limits[name] = (float(limit.get("lower", 0.0)), float(limit.get("upper", 0.0)))
            except ValueError:
                limits[name] = (0.0, 0.0)
        elif kind == "continuous":
            limits[name] = (-math.inf, math.inf)
    out.write_bytes(etree.tostring(root))
    return _Tree(parent, frozenset(geometry), limits)


def _find_mesh(name: str, urdf: Path, mesh_dirs: Sequence[Path], link: str) -> Path:
    rest = name
    for prefix in ("package://", "file://"):
        if rest.startswith(prefix):
            rest = rest[len(prefix) :]
    candidates: list[Path] = []
    if Path(rest).is_absolute():
        candidates.append(Path(rest))
    else:
        parts = Path(rest).parts
        for folder in (urdf.parent, *mesh_dirs):
            candidates.append(folder / rest)
            if name.startswith("package://") and len(parts) > 1:
                candidates.append(folder.joinpath(*parts[1:]))
    for c in candidates:
        if c.is_file():
            return c.resolve()
    looked = ", ".join(str(c) for c in candidates)
    raise SourceNotFoundError(
        f"link {link!r}: no collision mesh {name!r} (looked for {looked}; pass the folder "
        "that holds it as mesh_dirs)",
        source=str(urdf),
    )
