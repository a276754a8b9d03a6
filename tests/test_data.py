"""The robot description files shipped as package data (``avservo.data_path``)."""

from __future__ import annotations

from pathlib import Path

import pytest

import avservo

SOURCE = Path(__file__).parent / "data"


@pytest.mark.parametrize("name", ["ur5.urdf", "panda.urdf"])
def test_shipped_file_is_the_tested_one(name):
    # the installed package carries the very file the URDF tests read from the source tree
    path = avservo.data_path(name)
    assert path.is_file()
    assert path.read_bytes() == (SOURCE / name).read_bytes()


def test_listing():
    assert avservo.data_files() == ["panda.urdf", "ur5.urdf"]


def test_ur5_from_shipped_urdf():
    robot = avservo.SerialChain.from_urdf(avservo.data_path("ur5.urdf"))
    assert robot.dof == 6
    assert "tool0" in robot.frames


@pytest.mark.parametrize("bad", ["ur6.urdf", "__init__.py", 3, None])
def test_unknown_name_is_a_config_error(bad):
    with pytest.raises(avservo.ConfigError) as e:
        avservo.data_path(bad)
    assert e.value.field == "name"
    assert "'ur5.urdf'" in str(e.value) and "'panda.urdf'" in str(e.value)
