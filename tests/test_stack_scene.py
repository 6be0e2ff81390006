"""Scene objects of a stack or robot file: parsing, validation messages, no simulator needed."""

from __future__ import annotations

import math
import subprocess
import sys
from typing import Any

import pytest

from cartesio_cli.errors import CartesioError
from cartesio_cli.stack.scene import SceneObject, rpy_to_quat, scene_objects_from_list

CRATE = {"name": "crate", "size": [0.2, 0.2, 0.2], "mass": 3, "pose": [1, 0, 0.1, 0, 0, 1.5708]}
TABLE = {"name": "table", "type": "table", "size": [1, 0.6, 0.7], "pose": [2, 0, 0], "fixed": True}


def test_valid_objects_take_their_values_and_defaults() -> None:
    crate, table = scene_objects_from_list([CRATE, TABLE])
    assert crate == SceneObject(
        name="crate", size=(0.2, 0.2, 0.2), mass=3.0, pos=(1.0, 0.0, 0.1), quat=crate.quat
    )
    assert crate.quat == pytest.approx((math.cos(0.7854), 0, 0, math.sin(0.7854)), abs=1e-5)
    assert (table.kind, table.fixed, table.pos, table.quat) == (
        "table",
        True,
        (2, 0, 0),
        (1, 0, 0, 0),
    )
    assert (table.mass, table.friction, table.rgba) == (1.0, 1.0, (0.8, 0.45, 0.2, 1.0))
    assert scene_objects_from_list(None) == []


def test_a_quaternion_pose_is_normalised_and_rpy_follows_urdf() -> None:
    (obj,) = scene_objects_from_list([{"name": "b", "pose": [0, 0, 0, 2, 0, 0, 2]}])
    assert obj.quat == pytest.approx((math.sqrt(0.5), 0, 0, math.sqrt(0.5)))
    # R = Rz(yaw) Ry(pitch) Rx(roll): a quarter turn about z is (cos 45°, 0, 0, sin 45°)
    assert rpy_to_quat(0, 0, math.pi / 2) == pytest.approx((math.sqrt(0.5), 0, 0, math.sqrt(0.5)))
    assert rpy_to_quat(math.pi, 0, 0) == pytest.approx((0, 1, 0, 0), abs=1e-12)


@pytest.mark.parametrize(
    ("entry", "words"),
    [
        ({"size": [1, 1, 1]}, "scene[0] needs a 'name'"),
        ({"name": ""}, "scene[0] name must be a name"),
        ({"name": "cube", "colour": "red"}, "scene object 'cube': unknown key 'colour'"),
        ({"name": "cube", "type": "sphere"}, "scene object 'cube' type must be one of box, table"),
        (
            {"name": "cube", "size": [1, 1]},
            "scene object 'cube' size must have 3 numbers, got [1, 1]",
        ),
        ({"name": "cube", "size": [1, 0, 1]}, "scene object 'cube' size[1] must be a finite"),
        ({"name": "cube", "size": [1, "x", 1]}, "scene object 'cube' size[1] must be a finite"),
        ({"name": "cube", "mass": 0}, "scene object 'cube' mass must be a finite number in (0"),
        ({"name": "cube", "mass": True}, "scene object 'cube' mass must be a finite number"),
        ({"name": "cube", "friction": -1}, "scene object 'cube' friction must be a finite number"),
        ({"name": "cube", "pose": [0, 0]}, "scene object 'cube' pose must have 3, 6 or 7 numbers"),
        (
            {"name": "cube", "pose": [0, 0, 0, 1]},
            "scene object 'cube' pose must have 3, 6 or 7 numbers",
        ),
        (
            {"name": "cube", "pose": [0, 0, math.inf]},
            "scene object 'cube' pose[2] must be a finite",
        ),
        ({"name": "cube", "pose": [0, 0, 0, 0, 0, 0, 0]}, "'cube' pose must end with a non-zero"),
        ({"name": "cube", "fixed": "yes"}, "scene object 'cube' fixed must be true or false"),
        ({"name": "cube", "rgba": [1, 0, 0]}, "scene object 'cube' rgba must have 4 numbers"),
        ({"name": "cube", "rgba": [255, 0, 0, 1]}, "scene object 'cube' rgba[0] must be a finite"),
    ],
)
def test_each_malformed_key_names_the_object_and_the_key(entry: dict[str, Any], words: str) -> None:
    with pytest.raises(CartesioError) as info:
        scene_objects_from_list([entry])
    assert words in info.value.format()


def test_the_list_itself_is_checked() -> None:
    with pytest.raises(CartesioError, match="duplicate scene object names: a"):
        scene_objects_from_list([{"name": "a"}, {"name": "a"}])
    with pytest.raises(CartesioError, match="scene must be a list"):
        scene_objects_from_list({"name": "a"})  # type: ignore[arg-type]
    with pytest.raises(CartesioError, match=r"scene\[1\] must be a mapping"):
        scene_objects_from_list([{"name": "a"}, "b"])


def test_a_misspelt_key_suggests_the_right_one() -> None:
    with pytest.raises(CartesioError) as info:
        SceneObject.from_dict({"name": "cube", "szie": [1, 1, 1]})
    assert info.value.suggestions == ["size"]


def test_importing_the_scene_does_not_import_mujoco() -> None:
    code = "import cartesio_cli.stack.scene, sys; assert 'mujoco' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
