"""The exceptions and warnings of the bag I/O core."""


class BagError(Exception):
    """Base class of every error raised by :mod:`can_bag`."""


class BagExistsError(BagError):
    """The writer's output directory exists and is not empty (rosbag2 refuses it too)."""


class BagNotFoundError(BagError):
    """The path names no bag: no such directory or file, or a directory without MCAP files."""


class CorruptBagError(BagError):
    """A file is not an MCAP file, or a record that is complete on disk does not decode."""


class UnsupportedBagError(BagError):
    """
    The bag is valid but uses what this core does not read.

    For example sqlite3 storage, file-level compression or a message encoding other than CDR.
    """


class MessageDefinitionError(BagError):
    """A message type's definition (.msg or .idl) is not found through the ament index."""


class TopicError(BagError):
    """A message's topic was never added to the writer, or a topic was added with two types."""


class TruncatedBagWarning(UserWarning):
    """
    A file ends before its footer: the recorder was killed or the copy was cut short.

    The reader yields every message of the records that are complete on disk and issues this
    warning once per file.
    """


class DamagedBagWarning(UserWarning):
    """
    A part of a file is damaged (a chunk whose CRC differs or that does not decompress).

    The part is skipped; the warning names the file, the byte offset and the topics whose
    messages were in it.
    """
