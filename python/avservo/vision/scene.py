"""The rendered camera's scene: the MJCF of a scenario's arm (the paper's or a chain's) with one
coloured sphere per feature point, grey links, a floor and a MuJoCo camera with the scenario
camera's pose and intrinsics (see :mod:`avservo.vision`)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config.rendered import RenderedCamera, _image_size
from ..plants.mujoco.build import MARKER_NAME, SITE_NAME, _fmt, _resolved, mjcf, mjcf_chain


@dataclass
class _View:
    """A scene's camera: image size, intrinsics in avservo's pixel coordinates, and the offset
    from continuous image coordinates to avservo's (the paper's image point is relative to the
    image centre)."""

    width: int
    height: int
    alpha: tuple[float, float]
    principal: tuple[float, float]  # continuous image coordinates (px)
    offset: tuple[float, float]  # avservo x = image coordinates - offset


#: The sensor's pixel pitch in MuJoCo's length units (any value: only ratios matter).
_PIXEL = 1e-3


def _set_camera(root: ET.Element, view: _View) -> None:
    """Intrinsics on the MJCF's camera "camera": MuJoCo's sensor model with one unit per pixel
    scaled by 1e-3 (so that the sensor size stays physical-looking)."""
    cam = root.find(".//camera[@name='camera']")
    assert cam is not None
    for k in ("fovy",):
        cam.attrib.pop(k, None)
    s = _PIXEL
    cam.set("resolution", f"{view.width} {view.height}")
    cam.set("sensorsize", _fmt([view.width * s, view.height * s]))
    cam.set("focalpixel", _fmt(view.alpha))
    # MuJoCo's principal point is measured from the image centre, positive to the left and up
    cam.set("principalpixel", _fmt([view.width / 2 - view.principal[0], view.height / 2 - view.principal[1]]))
    vis = root.find("visual")
    if vis is None:
        vis = ET.SubElement(root, "visual")
    glob = vis.find("global")
    if glob is None:
        glob = ET.SubElement(vis, "global")
    glob.set("offwidth", str(view.width))
    glob.set("offheight", str(view.height))


def _add_materials(root: ET.Element, colors: list[tuple[float, float, float]]) -> None:
    asset = root.find("asset")
    if asset is None:
        asset = ET.Element("asset")
        root.insert(1, asset)
    for i, c in enumerate(colors):
        ET.SubElement(
            asset,
            "material",
            name=f"marker{i}",
            rgba=_fmt([*c, 1.0]),
            specular="0",
            shininess="0",
            emission="0.6",
        )
    ET.SubElement(asset, "material", name="arm", rgba="0.55 0.55 0.55 1", specular="0.2")


def _grey_geoms(root: ET.Element, radius: float) -> None:
    """The arm's geoms grey, of ``radius`` (removed if 0); the floor darker."""
    for parent in root.iter():
        for g in list(parent.findall("geom")):
            if g.get("name", "").startswith("marker"):
                continue
            g.attrib.pop("rgba", None)
            if g.get("type") == "plane":
                g.set("rgba", "0.35 0.35 0.35 1")
            elif radius == 0:
                parent.remove(g)
            else:
                g.set("material", "arm")
                g.set("size", repr(float(radius)))


def _paper_scene(sc: Any, cam: RenderedCamera, prefix: str) -> tuple[str, _View, int]:
    colors = cam.marker._check(1, f"{prefix}.marker")
    w, h = _image_size(cam.image_size, (1000, 1000), prefix)
    c = sc.camera
    view = _View(w, h, (float(c.alpha_x), float(c.alpha_y)), (w / 2, h / 2), (w / 2, h / 2))
    root = ET.fromstring(mjcf(sc, image_size=(w, h)))
    for parent in root.iter():
        for child in list(parent):
            if child.get("name") in (SITE_NAME, MARKER_NAME):
                parent.remove(child)
    l3 = float(sc.robot.link_lengths[2])
    link3 = root.find(".//body[@name='link3']")
    assert link3 is not None
    # link 3's capsule ends short of the tip, so that the marker on the tip is not inside it
    for g in link3.findall("geom"):
        if g.get("type") == "capsule":
            rad = float(cam.arm_radius)
            g.set("fromto", _fmt([0, 0, 0, max(l3 - 2 * rad - float(cam.marker.radius), 0.0), 0, 0]))
    ET.SubElement(
        link3,
        "geom",
        name="marker0",
        type="sphere",
        pos=_fmt([l3, 0, 0]),
        size=repr(float(cam.marker.radius)),
        material="marker0",
    )
    _add_materials(root, colors)
    _grey_geoms(root, float(cam.arm_radius))
    _set_camera(root, view)
    return ET.tostring(root, encoding="unicode"), view, 3


def _chain_scene(sc: Any, cam: RenderedCamera, prefix: str) -> tuple[str, _View, int]:
    m = len(sc.points)
    colors = cam.marker._check(m, f"{prefix}.marker")
    c = sc.camera
    u0, v0 = float(c.u0), float(c.v0)
    default = (round(2 * u0), round(2 * v0)) if u0 >= 4 and v0 >= 4 else None
    w, h = _image_size(cam.image_size, default, prefix)
    view = _View(w, h, (float(c.alpha_x), float(c.alpha_y)), (u0, v0), (0.0, 0.0))
    root = ET.fromstring(mjcf_chain(sc.robot, sc.points, c, image_size=(w, h)))
    bodies = list(root.find("worldbody").iter("body"))  # type: ignore[union-attr]
    for body in bodies:
        child = body.find("body")
        if child is not None:
            p = np.array([float(v) for v in child.get("pos", "0 0 0").split()])
            if np.linalg.norm(p) > 1e-6:
                ET.SubElement(body, "geom", type="capsule", fromto=_fmt([0, 0, 0, *p]), size="0.01")
    for i, (link, off) in enumerate(_resolved(sc.robot, sc.points)):
        ET.SubElement(
            bodies[link],
            "geom",
            name=f"marker{i}",
            type="sphere",
            pos=_fmt(off),
            size=repr(float(cam.marker.radius)),
            material=f"marker{i}",
        )
    for site in root.iter("site"):
        site.set("rgba", "0 0 0 0")  # the points' sites would hide a marker of their size
    world = root.find("worldbody")
    assert world is not None
    world.insert(0, ET.Element("light", pos="0 0 3", dir="0 0 -1", directional="true", diffuse="0.6 0.6 0.6"))
    world.insert(0, ET.Element("geom", name="floor", type="plane", size="3 3 0.01", pos="0 0 -0.002"))
    for g in root.iter("geom"):
        g.set("contype", "0")
        g.set("conaffinity", "0")
    _add_materials(root, colors)
    _grey_geoms(root, float(cam.arm_radius))
    _set_camera(root, view)
    return ET.tostring(root, encoding="unicode"), view, len(sc.robot.joints)
