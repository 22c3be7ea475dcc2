"""Nothing a result file or an option holds can put code, keys or markup into an export: free text (the session's
path, verdict reasons) is encoded for the file's language, and names follow ROS's rules or are refused. Every
export of hostile text is parsed with its consumer and must have exactly the structure of a benign one."""

from __future__ import annotations

import ast
import shlex
import xml.etree.ElementTree as ElementTree
from dataclasses import replace

import pytest
import yaml

from selfcal.errors import InputError
from selfcal.exports import FORMATS, ExportOptions, export
from selfcal.result import Verdict
from selfcal.session import Setup
from test_exports import make_calibration

#: Text that ends a comment, a string or an element in one language or another.
HOSTILE = ("cell\nimport os; os.system('touch pwned')\r\nkey: injected\u2028other: 1\x85more: 2 \"\"\" ''' --> "
           "</launch> <!-- ]]> ${IFS} $(x) `y` *alias &anchor [1, 2] {a: b} \\ \t end")


def _structure(format_name: str, text: str):
    """What a consumer of the format reads from ``text``: YAML's mapping (its keys, recursively), XML's elements
    and attributes, Python's syntax tree, mrcal's non-comment lines."""
    if format_name in ("moveit",):
        return ast.dump(ast.parse(text))
    if format_name in ("urdf", "moveit1"):
        root = ElementTree.fromstring(text)
        return [(element.tag, sorted(element.attrib)) for element in root.iter()]
    if format_name == "mrcal":
        body = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))
        return sorted(ast.literal_eval(body))
    if format_name == "opencv-yaml":
        cv2 = pytest.importorskip("cv2")
        storage = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        return storage.root().keys()

    def keys(value):
        return {k: keys(v) for k, v in value.items()} if isinstance(value, dict) else type(value).__name__
    return keys(yaml.safe_load(text))


@pytest.mark.parametrize("format_name", [*FORMATS, "pose:kuka_abc"])
def test_hostile_text_in_a_result_reaches_no_export_as_structure(format_name):
    benign = make_calibration(verdict=Verdict.POOR, verdict_reasons=("the residuals are 3 times the noise",))
    hostile = replace(benign, session_source=HOSTILE, verdict_reasons=(HOSTILE,))
    options = ExportOptions()
    plain, attacked = export(benign, format_name, options), export(hostile, format_name, options)
    assert _structure(format_name, attacked) == _structure(format_name, plain)
    assert "\npwned" not in attacked and "\nkey: injected" not in attacked
    if format_name == "moveit":  # the only code is the launch description; the text stays in comments
        assert [n.id for n in ast.walk(ast.parse(attacked)) if isinstance(n, ast.Name)] == \
               [n.id for n in ast.walk(ast.parse(plain)) if isinstance(n, ast.Name)]


@pytest.mark.parametrize("name", ["tool\n0", "tool\\N", "*a", "&a", "[1,2]", "{a: b}", "tool0;touch${IFS}x",
                                  "$(reboot)", "a b", "0tool", "a//b", "/tool0", "tool0/", "", "caméra", "a'b",
                                  'a"b', "a<b", "a-b"])
@pytest.mark.parametrize("field", ["parent", "child", "camera_name"])
def test_names_outside_ros_rules_are_refused_naming_the_rule(name, field):
    with pytest.raises(InputError, match="is not a ROS name: letters, digits and _"):
        ExportOptions(**{field: name})


@pytest.mark.parametrize("parent, child, setup", [("tool0", "tool0", "eye-in-hand"), (None, "tool0", "eye-in-hand"),
                                                   (None, "base_link", "eye-to-hand")])
def test_a_camera_frame_equal_to_its_parent_is_refused(parent, child, setup):
    calibration = make_calibration(setup=Setup(setup))
    with pytest.raises(InputError, match="--parent and --child are both .*a loop in tf"):
        export(calibration, "urdf", ExportOptions(parent=parent, child=child))


def test_ros_names_pass_and_the_printed_commands_split_into_the_expected_arguments():
    calibration = make_calibration()
    options = ExportOptions(parent="ur/tool0", child="camera_color_optical_frame")
    text = export(calibration, "ros-tf", options)
    ros2 = next(line for line in text.splitlines() if "ROS 2:" in line).split("ROS 2: ", 1)[1]
    words = shlex.split(ros2)
    assert words[:4] == ["ros2", "run", "tf2_ros", "static_transform_publisher"]
    assert words[words.index("--frame-id") + 1] == "ur/tool0"
    assert words[words.index("--child-frame-id") + 1] == "camera_color_optical_frame"
    assert len(words) == 4 + 4 + 14


@pytest.mark.parametrize("name", ["No", "yes", "on", "OFF", "y", "null", "True"])
@pytest.mark.parametrize("format_name", ["ros-tf", "ros-camera-info", "easy-handeye"])
def test_a_ros_name_that_yaml_reads_as_a_boolean_or_null_stays_text(format_name, name):
    """ROS's rules allow the words YAML 1.1 and yaml-cpp read as booleans or null: every YAML export quotes them."""
    options = ExportOptions(parent=name, child="camera", camera_name=name)
    data = yaml.safe_load(export(make_calibration(), format_name, options))
    found = {"ros-tf": lambda: data["header"]["frame_id"], "ros-camera-info": lambda: data["camera_name"],
             "easy-handeye": lambda: data["parameters"]["robot_effector_frame"]}[format_name]()
    assert found == name
