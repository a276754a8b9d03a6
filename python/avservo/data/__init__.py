"""Robot description files shipped with avservo, for the tutorials and your own experiments.

- ``ur5.urdf``: the UR5 in the style of ROS-Industrial's ``ur_description`` (visuals,
  collisions and transmissions left out; no rotor inertia, as vendors ship it).
- ``panda.urdf``: the Franka Emika Panda with its hand and two prismatic fingers, from
  example-robot-data (Apache-2.0, ``panda.LICENSE``).

    >>> import avservo
    >>> robot = avservo.SerialChain.from_urdf(avservo.data_path("ur5.urdf"))
    >>> robot.dof
    6
"""

from __future__ import annotations

from pathlib import Path

from .._errors import ConfigError

__all__ = ["data_files", "data_path"]

_DIR = Path(__file__).resolve().parent


def data_files() -> list[str]:
    """The names of the shipped robot description files (``"panda.urdf"``, ``"ur5.urdf"``)."""
    return sorted(p.name for p in _DIR.iterdir() if p.suffix in (".urdf", ".xml"))


def data_path(name: str) -> Path:
    """The path of a shipped robot description file, e.g. ``avservo.data_path("ur5.urdf")``.

    Raises :class:`avservo.ConfigError` naming ``name`` and the available files when there is
    no such file.
    """
    files = data_files()
    if not isinstance(name, str) or name not in files:
        expected = "one of " + ", ".join(repr(f) for f in files)
        raise ConfigError(f"invalid name: expected {expected}, got {name!r}", "name", expected)
    return _DIR / name
