"""
QoS choices of the recorder and the player, made as rosbag2 makes them (rosbag2_storage qos.cpp).

The recorder subscribes with the QoS that connects to every publisher it sees; the player
offers the QoS the recorded publishers offered, where they agreed. Only reliability and
durability decide whether a publisher and a subscription connect, so only those two are
adapted. The recorder keeps all it receives from reliable publishers (a queue that is full
makes the reliable protocol resend later instead of dropping: what the publishers still hold is
recorded, however long the recorder was held up); from best-effort ones, and the player's
publishers, keep-last with a deep queue. The other policies stay at their defaults.
"""

from typing import Sequence

from can_bag.records import QosProfile

DEFAULT_DEPTH = 100
"""Keep-last depth of the recorder's subscriptions and the player's publishers."""


def adapt_request_to_offers(offers: Sequence[QosProfile],
                            depth: int = DEFAULT_DEPTH) -> QosProfile:
    """
    Return the subscription QoS that connects to publishers offering ``offers``.

    Reliable only if every publisher is reliable (a reliable subscription does not connect to
    a best-effort publisher); transient-local only if every publisher is (then the latched
    messages are recorded too). No publisher yet: reliable and volatile. Reliable: keep all
    (the reader never drops what it was sent; ``depth`` is then only informative); best
    effort: keep last ``depth``.
    """
    reliable = all(o.reliability == 'reliable' for o in offers)
    transient = bool(offers) and all(o.durability == 'transient_local' for o in offers)
    return QosProfile(history='keep_all' if reliable else 'keep_last', depth=depth,
                      reliability='reliable' if reliable else 'best_effort',
                      durability='transient_local' if transient else 'volatile')


def adapt_offer_to_recorded(profiles: Sequence[QosProfile],
                            depth: int = DEFAULT_DEPTH) -> QosProfile:
    """
    Return the publisher QoS that replays a topic recorded with ``profiles``.

    When all recorded publishers agreed on reliability and durability, those; otherwise (or
    with none recorded, or with values that are not concrete, such as 'unknown') reliable and
    volatile, rosbag2's default offer.
    """
    reliability = {p.reliability for p in profiles}
    durability = {p.durability for p in profiles}
    chosen_reliability = reliability.pop() if len(reliability) == 1 else 'reliable'
    chosen_durability = durability.pop() if len(durability) == 1 else 'volatile'
    if chosen_reliability not in ('reliable', 'best_effort'):
        chosen_reliability = 'reliable'
    if chosen_durability not in ('volatile', 'transient_local'):
        chosen_durability = 'volatile'
    return QosProfile(history='keep_last', depth=depth, reliability=chosen_reliability,
                      durability=chosen_durability)
