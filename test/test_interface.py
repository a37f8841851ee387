"""ptss_aftc.interface: the topic and joint names are valid ROS names, relative (so a
namespace or remap moves them; /clock is global by ROS convention), distinct, and each
is documented in docs/interface.md."""
from __future__ import annotations

from pathlib import Path
import re

import pytest

from ptss_aftc import interface

ROOT = Path(__file__).resolve().parent.parent
TOPICS = {k: v for k, v in vars(interface).items()
          if k.isupper() and isinstance(v, str) and not k.endswith('_JOINT')}
JOINTS = {k: v for k, v in vars(interface).items() if k.endswith('_JOINT')}
# A ROS 2 topic name: tokens of [A-Za-z0-9_] not starting with a digit, separated by
# single '/', an optional leading '/' (absolute) and no trailing '/'.
ROS_NAME = re.compile(r'/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')


def test_the_module_has_the_topics_of_the_loading_loop():
    assert {'ELS_JOINT_STATES', 'ACTUATOR_JOINT_STATES', 'ACTUATOR_COMMAND', 'TORQUE_REFERENCE',
            'MOTOR_VOLTAGE', 'CLOCK'} <= set(TOPICS)


@pytest.mark.parametrize('name', sorted(TOPICS))
def test_topic_is_a_valid_ros_name_and_relative_except_the_clock(name):
    topic = TOPICS[name]
    assert ROS_NAME.fullmatch(topic), topic
    assert topic.startswith('/') == (name == 'CLOCK')


def test_topics_and_joints_are_distinct():
    assert len(set(TOPICS.values())) == len(TOPICS)
    assert len(set(JOINTS.values())) == len(JOINTS) == 2
    assert all(re.fullmatch(r'[a-z_]+', j) for j in JOINTS.values())


@pytest.mark.parametrize('name', sorted(TOPICS))
def test_every_topic_is_documented_in_the_interface_doc(name):
    doc = (ROOT / 'docs' / 'interface.md').read_text(encoding='utf8')
    assert f'`{TOPICS[name]}`' in doc or f'`{TOPICS[name].lstrip("/")}`' in doc
