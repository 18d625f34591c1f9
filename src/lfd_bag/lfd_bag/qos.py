"""QoS between rclpy and the bag: conversions, and rosbag2's rules for matching recorded offers.

rosbag2_storage's ``Rosbag2QoS``: the recorder requests what every publisher offers
(`subscription_qos`, adapt_request_to_offers); the player offers what every recorded publisher
offered (`publisher_qos`, adapt_offer_to_recorded_offers).
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.topic_endpoint_info import TopicEndpointInfo

from lfd_bag.schema import Durability, History, Liveliness, QosProfile, Reliability


def bag_profile(profile: QoSProfile) -> QosProfile:
    """An rclpy profile (as a publisher offers it) in the form the bag stores."""
    return QosProfile(
        history=History(int(profile.history)),
        depth=profile.depth,
        reliability=Reliability(int(profile.reliability)),
        durability=Durability(int(profile.durability)),
        deadline_ns=profile.deadline.nanoseconds,
        lifespan_ns=profile.lifespan.nanoseconds,
        liveliness=Liveliness(int(profile.liveliness)),
        liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def subscription_qos(publishers: list[TopicEndpointInfo], depth: int) -> QoSProfile:
    """What to request from a topic's publishers so as to match all of them, KEEP_LAST `depth`.

    Reliable if every publisher offers reliable, transient local if every one offers it.
    """
    reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def publisher_qos(recorded: list[QosProfile], depth: int) -> QoSProfile:
    """What to offer in place of a topic's recorded publishers, KEEP_LAST `depth`.

    Their common profile if they agree on every policy that affects matching (reliability,
    durability, deadline, liveliness and its lease); otherwise, or with nothing recorded, the
    default (reliable, volatile).
    """
    matching = {
        (p.reliability, p.durability, p.deadline_ns, p.liveliness, p.liveliness_lease_duration_ns)
        for p in recorded
    }
    if len(matching) != 1:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth)
    profile = recorded[0]
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy(profile.reliability.value),
        durability=DurabilityPolicy(profile.durability.value),
        deadline=Duration(nanoseconds=profile.deadline_ns),
        lifespan=Duration(nanoseconds=profile.lifespan_ns),
        liveliness=LivelinessPolicy(profile.liveliness.value),
        liveliness_lease_duration=Duration(nanoseconds=profile.liveliness_lease_duration_ns),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )
