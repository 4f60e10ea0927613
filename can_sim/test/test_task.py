"""TaskSpec parsing and instance naming."""

from can_sim import TaskSpec
import pytest


def test_parse_names_instances_per_kind_in_task_order():
    spec = TaskSpec.parse('point_mass:reach+obstacle+door+obstacle+speed_limit+force')
    assert spec.robot == 'point_mass'
    assert spec.kinds == ('obstacle', 'door', 'obstacle', 'speed_limit', 'force')
    assert spec.instances == ('reach', 'obstacle_0', 'door_0', 'obstacle_1', 'speed_limit_0',
                              'force_0')
    assert spec.kind_of('obstacle_1') == 'obstacle'
    assert spec.kind_of('reach') == 'reach'


@pytest.mark.parametrize('text', ['point_mass:reach', 'articulated:reach+door+door',
                                  'articulated:reach+obstacle+speed_limit+force'])
def test_str_round_trips(text):
    assert str(TaskSpec.parse(text)) == text
    assert TaskSpec.parse(str(TaskSpec.parse(text))) == TaskSpec.parse(text)


@pytest.mark.parametrize('text, word', [
    ('point_mass', ':'), ('rover:reach', 'robot'), ('point_mass:obstacle', 'reach'),
    ('point_mass:reach+wall', 'kind'), ('point_mass:reach+reach', 'kind')])
def test_malformed_tasks_raise(text, word):
    with pytest.raises(ValueError, match=word):
        TaskSpec.parse(text)


def test_unknown_instance_raises():
    with pytest.raises(KeyError):
        TaskSpec.parse('point_mass:reach+door').kind_of('door_1')
