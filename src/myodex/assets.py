"""Where the hands, the ContactDB objects and the MyoDM reference motions come from.

The MyoHand, the objects and the reference motions are read from the installed ``myosuite`` package,
the Adroit hand and arm from the installed ``gymnasium-robotics`` package (both located without
importing them, so their registration side effects never run). Hand+object models are composed in
memory: myosuite's own ``TrackEnv`` writes a processed XML next to its assets, which fails on
read-only installs and races between parallel workers.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import xml.etree.ElementTree as ET
from pathlib import Path


HAND_TEMPLATE = "envs/myo/assets/hand/myohand_object.xml"
OBJECT_DIR = "simhive/object_sim"
REFERENCE_DIR = "envs/myo/myodm/data"
OBJECT_PLACEHOLDER = "OBJECT_NAME"
OBJECT_COMMON = "simhive/object_sim/common.xml"  # the objects' default class ("grab")
OBJECT_MESHDIR = "simhive/myo_sim"  # object asset files are written relative to this directory
ADROIT_TEMPLATE = "envs/assets/adroit_hand/adroit_relocate.xml"  # Adroit arm + hand + table (+ a ball)


class AssetError(RuntimeError):
    """The myosuite installation does not provide a file myodex needs."""


def _package_root(package: str, install: str) -> Path:
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        raise AssetError(f"{package} is not installed: run `make demo` or `pip install {install}`.")
    return Path(spec.origin).parent


@functools.cache
def myosuite_root() -> Path:
    return _package_root("myosuite", "myosuite==2.12.2")


@functools.cache
def gymnasium_robotics_root() -> Path:
    return _package_root("gymnasium_robotics", "gymnasium-robotics")


def reference_dir() -> Path:
    return myosuite_root() / REFERENCE_DIR


def reference_path(object_name: str, motion: str) -> Path:
    path = reference_dir() / f"MyoHand_{object_name}_{motion}.npz"
    if not path.is_file():
        raise AssetError(f"reference motion {path} is missing from the myosuite install")
    return path


def object_names() -> list[str]:
    """Objects that ship a ContactDB mesh set."""
    root = myosuite_root() / OBJECT_DIR
    return sorted(p.name for p in root.iterdir() if (p / "body.xml").is_file())


def _inline_includes(element: ET.Element, base_dir: Path) -> None:
    """Replace every <include file=...> by the children of the included file (recursively).

    MuJoCo resolves include paths relative to the main model file's directory, so ``base_dir`` is
    that directory for every nesting level.
    """
    for parent in list(element.iter()):
        for child in list(parent):
            if child.tag != "include":
                continue
            included = ET.parse(base_dir / child.attrib["file"]).getroot()
            _inline_includes(included, base_dir)
            position = list(parent).index(child)
            parent.remove(child)
            for offset, grandchild in enumerate(list(included)):
                parent.insert(position + offset, grandchild)


def _self_contained(template: Path, text: str) -> str:
    """``text`` (the contents of ``template``) with includes inlined and asset directories absolute."""
    root = ET.fromstring(text)
    _inline_includes(root, template.parent)
    for compiler in root.iter("compiler"):
        for key in ("meshdir", "texturedir"):
            if key in compiler.attrib:
                compiler.set(key, os.path.normpath(template.parent / compiler.attrib[key]) + os.sep)
    return ET.tostring(root, encoding="unicode")


def _check_object(object_name: str) -> None:
    if not (myosuite_root() / OBJECT_DIR / object_name / "body.xml").is_file():
        raise AssetError(f"object '{object_name}' has no model under {myosuite_root() / OBJECT_DIR}")


def compose_model_xml(object_name: str) -> str:
    """The MyoHand + table + ``object_name`` scene as one self-contained XML string."""
    _check_object(object_name)
    template = myosuite_root() / HAND_TEMPLATE
    return _self_contained(template, template.read_text().replace(OBJECT_PLACEHOLDER, object_name))


def object_model_xml(object_name: str) -> str:
    """``object_name`` alone, mounted exactly as in the MyoHand scene (``HAND_TEMPLATE``): body at
    (0, 0, 0.035) on a table top at z = 0, three slides and three hinges, myosuite's ``grab`` defaults.

    The Adroit scene attaches this body, so both robots share the object's joints, pose convention
    and reference frame."""
    _check_object(object_name)
    template = myosuite_root() / HAND_TEMPLATE
    hand_scene = ET.fromstring(template.read_text().replace(OBJECT_PLACEHOLDER, object_name))
    mount = next(b for b in hand_scene.iter("body") if b.get("name") == object_name)
    root = ET.Element("mujoco", model=object_name)
    asset_dir = os.path.relpath(myosuite_root() / OBJECT_MESHDIR, template.parent)
    ET.SubElement(root, "compiler", angle="radian", meshdir=asset_dir, texturedir=asset_dir)
    for include in hand_scene.iter("include"):
        if include.get("file", "").endswith(("object_sim/common.xml", f"{object_name}/assets.xml")):
            ET.SubElement(root, "include", file=include.get("file"))
    ET.SubElement(root, "worldbody").append(mount)
    return _self_contained(template, ET.tostring(root, encoding="unicode"))


def adroit_model_xml() -> str:
    """gymnasium-robotics' Adroit relocate scene (arm, hand, table, its ball) as one self-contained XML string."""
    template = gymnasium_robotics_root() / ADROIT_TEMPLATE
    if not template.is_file():
        raise AssetError(f"{template} is missing from the gymnasium-robotics install")
    return _self_contained(template, template.read_text())
