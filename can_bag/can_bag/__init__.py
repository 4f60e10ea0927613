"""
Bag record/replay core: rosbag2-compatible MCAP bags, written and read without rclpy.

    from can_bag import BagWriter, TopicMetadata, open_bag

    with BagWriter('bags/run1') as writer:                 # bags/run1/run1_0.mcap
        writer.add_topic(TopicMetadata('/can/action', 'can_msgs/msg/Action'))
        writer.write('/can/action', cdr_bytes, log_time_ns=t_recv, publish_time_ns=t_sent)
    for message in open_bag('bags/run1').messages(topics=['/can/action']):
        print(message.log_time_ns, len(message.data))

The files are what Jazzy's ``ros2 bag record -s mcap`` writes (see docs/bags.md for the exact
compatibility facts); the recorder and player nodes in :mod:`can_policy.ros` are thin shells
over :class:`BagWriter` and :class:`BagReader`.
"""

from can_bag.definitions import message_definition, type_hash
from can_bag.errors import (
    BagError, BagExistsError, BagNotFoundError, CorruptBagError, DamagedBagWarning,
    MessageDefinitionError, TopicError, TruncatedBagWarning, UnsupportedBagError)
from can_bag.metadata import info_from_yaml, info_to_yaml
from can_bag.playback import parse_remaps, schedule
from can_bag.reader import BagReader, open_bag, reindex
from can_bag.records import (
    BagInfo, BagMessage, FileInformation, INFINITE_NS, MessageDefinition, QosProfile,
    TopicInformation, TopicMetadata)
from can_bag.writer import BagWriter, write_metadata, WriterOptions

__all__ = [
    'BagError', 'BagExistsError', 'BagInfo', 'BagMessage', 'BagNotFoundError', 'BagReader',
    'BagWriter', 'CorruptBagError', 'DamagedBagWarning', 'FileInformation', 'INFINITE_NS',
    'MessageDefinition', 'MessageDefinitionError', 'QosProfile', 'TopicError',
    'TopicInformation', 'TopicMetadata',
    'TruncatedBagWarning', 'UnsupportedBagError', 'WriterOptions', 'info_from_yaml',
    'info_to_yaml', 'message_definition', 'open_bag', 'parse_remaps', 'reindex', 'schedule',
    'type_hash', 'write_metadata',
]
