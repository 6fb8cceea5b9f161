"""A ROS 2 participant over Zenoh, as rmw_zenoh_cpp joins a graph, with no ROS installed.

A ROS 2 Jazzy (or later) system running ``rmw_zenoh_cpp`` and its router sees
this node's topics in ``ros2 topic list`` and ``ros2 topic echo``, and this
node hears the robot's. What goes on the wire follows rmw_zenoh's design
(github:ros2/rmw_zenoh, ``docs/design.md`` and ``liveliness_utils.cpp``):

* data on ``<domain>/<topic>/<pkg>::msg::dds_::<Type>_/<RIHS01 hash>``, each
  payload CDR with its 4-byte encapsulation header;
* each sample's attachment: its sequence number (int64), source time stamp
  (int64 ns) and the publisher's 16-byte GID, in Zenoh's serialisation;
* liveliness tokens ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<NN|MP|MS>/
  <enclave>/<namespace>/<node>[/<topic>/<type>/<hash>/<qos>]``, with ``/`` in
  names written ``%``; an entity's GID is the XXH3-128 of its token;
* transient-local publishers keep their last ``depth`` samples for late
  subscribers: a Zenoh AdvancedPublisher with a cache and publisher detection
  (what rmw_zenoh uses since Zenoh 1.2), and a queryable under the session's
  id for the querying subscribers of earlier releases.

The QoS part of a token writes reliability, durability, history and depth
out in full, where rmw_zenoh leaves a value equal to its default empty: the
defaults changed between releases (durability was transient local, then
volatile), and a value written out is read the same by all of them.
"""

from __future__ import annotations

import json
import os
import re
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from dictionary import InputError
from ingest.ros2_types import dds_name, ros_name, type_hash

ADMIN_SPACE = "@ros2_lv"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"  # where rmw_zenohd listens by default
CONNECT_TIMEOUT_MS = 3000
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.\-]+):(\d{1,5})$")
_RELIABILITY = {"reliable": 1, "best_effort": 2}
_DURABILITY = {"transient_local": 1, "volatile": 2}
_KEEP_LAST = 1


class Ros2Error(InputError):
    """The ROS 2 link cannot be made or used: one line naming the option and what to try."""


@dataclass(frozen=True)
class Qos:
    """The QoS a publisher offers or a subscription asks for (rmw_zenoh matches any with any)."""

    reliability: str = "reliable"
    durability: str = "volatile"
    depth: int = 10

    def __post_init__(self) -> None:
        if (
            self.reliability not in _RELIABILITY
            or self.durability not in _DURABILITY
            or self.depth < 1
        ):
            raise ValueError(f"not a QoS rmw_zenoh can state: {self}")

    def keyexpr(self) -> str:
        """rmw_zenoh's
        ``<reliability>:<durability>:<history>,<depth>:<deadline>:<lifespan>:<liveliness>``;
        deadline, lifespan and liveliness are left at their defaults (infinite, automatic)."""
        return (
            f"{_RELIABILITY[self.reliability]}:{_DURABILITY[self.durability]}:{_KEEP_LAST},{self.depth}"
            ":,:,:,,"
        )

    @classmethod
    def parse(cls, text: str) -> Qos | None:
        """The reliability, durability and depth of a token's QoS part (None where it cannot be
        read)."""
        parts = text.split(":")
        if len(parts) < 3:
            return None
        names = (
            {str(v): k for k, v in _RELIABILITY.items()},
            {str(v): k for k, v in _DURABILITY.items()},
        )
        depth = parts[2].partition(",")[2]
        return cls(
            names[0].get(parts[0], "reliable"),
            names[1].get(parts[1], "volatile"),
            int(depth) if depth.isdigit() and int(depth) > 0 else 10,
        )


# /tf_static and /robot_description, as ROS 2 latches them
LATCHED = Qos(durability="transient_local", depth=1)


def mangle(name: str) -> str:
    """A name as a token holds it: every ``/`` written ``%`` (an empty name is ``%``)."""
    return name.replace("/", "%") if name else "%"


def demangle(text: str) -> str:
    return text.replace("%", "/")


def topic_key(domain: int, topic: str, type_name: str) -> str:
    """The key a topic's samples are put on."""
    return f"{domain}/{topic.strip('/')}/{dds_name(type_name)}/{type_hash(type_name)}"


def node_token(domain: int, zid: str, node_id: int, namespace: str, node: str) -> str:
    names = f"{mangle(namespace)}/{mangle(node)}"
    return f"{ADMIN_SPACE}/{domain}/{zid}/{node_id}/{node_id}/{NODE}/%/{names}"


def entity_token(
    domain: int,
    zid: str,
    node_id: int,
    entity_id: int,
    kind: str,
    namespace: str,
    node: str,
    topic: str,
    type_name: str,
    qos: Qos,
) -> str:
    """The liveliness token of a publisher (``MP``) or subscription (``MS``)."""
    return (
        f"{ADMIN_SPACE}/{domain}/{zid}/{node_id}/{entity_id}/{kind}/%/{mangle(namespace)}/{mangle(node)}/"
        f"{mangle(topic)}/{dds_name(type_name)}/{type_hash(type_name)}/{qos.keyexpr()}"
    )


def gid(token: str) -> bytes:
    """An entity's GID: the XXH3-128 of its token, the low 64 bits first, each little-endian."""
    import xxhash

    return xxhash.xxh3_128(token.encode()).intdigest().to_bytes(16, "little")


def attachment(sequence: int, source_ns: int, source_gid: bytes) -> bytes:
    """A sample's attachment: int64 sequence number, int64 source time (ns), the GID as a byte
    sequence."""
    from zenoh.ext import Int64, z_serialize

    return z_serialize((Int64(sequence), Int64(source_ns), source_gid)).to_bytes()


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source time in ns, GID) of a sample's attachment."""
    if len(data) < 17 or data[16] != 16 or len(data) != 33:
        raise ValueError(f"not an rmw_zenoh attachment ({len(data)} bytes)")
    return (
        int.from_bytes(data[:8], "little", signed=True),
        int.from_bytes(data[8:16], "little", signed=True),
        data[17:33],
    )


@dataclass(frozen=True)
class Entity:
    """A node, publisher or subscription that a graph's liveliness tokens announce."""

    kind: str  # NN, MP, MS (or SS, SC: services)
    zid: str
    namespace: str
    node: str
    topic: str | None = None
    type_name: str | None = None
    type_hash: str | None = None
    qos: Qos | None = None

    @property
    def node_name(self) -> str:
        return f"{self.namespace.rstrip('/')}/{self.node}"


def parse_token(key: str) -> Entity | None:
    """The entity a liveliness token announces; None for keys that are not rmw_zenoh's."""
    parts = key.split("/")
    if len(parts) < 9 or parts[0] != ADMIN_SPACE:
        return None
    kind, namespace, node = parts[5], demangle(parts[7]), demangle(parts[8])
    if kind == NODE or len(parts) < 13:
        return Entity(kind, parts[2], namespace, node)
    try:
        type_name = ros_name(parts[10])
    except ValueError:
        type_name = parts[10]
    return Entity(
        kind,
        parts[2],
        namespace,
        node,
        demangle(parts[9]),
        type_name,
        parts[11],
        Qos.parse(parts[12]),
    )


def check_endpoint(text: str, option: str = "`ros2`") -> str:
    """A Zenoh locator such as ``tcp/192.168.1.20:7447``; Ros2Error naming the option otherwise."""
    m = _ENDPOINT.match(text.strip())
    if m is None or not 0 < int(m[3]) < 65536:
        raise Ros2Error(
            f"{text!r} is not a Zenoh endpoint",
            path=option,
            hint=f"give the router's address as PROTOCOL/HOST:PORT, e.g. {DEFAULT_ENDPOINT}",
        )
    return text.strip()


def check_domain(value: int | None) -> int:
    """``--domain``, else ROS_DOMAIN_ID, else 0; ROS 2 domains run 0 to 232."""
    if value is None:
        env = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if not env:
            return 0
        if not env.isdigit():
            raise Ros2Error(
                f"ROS_DOMAIN_ID={env!r} is not a domain number",
                path="ROS_DOMAIN_ID",
                hint="set it to 0..232, or pass `domain`",
            )
        value = int(env)
    if not 0 <= value <= 232:
        raise Ros2Error(f"{value} is not a ROS 2 domain (0..232)", field="`domain`")
    return value


def session_config(endpoint: str):
    """A peer that connects to ``endpoint`` only: no multicast, no gossip, no listening socket.

    The router (rmw_zenohd, with its default ``peers_failover_brokering``) routes between this peer
    and the robot's. ``ZENOH_SESSION_CONFIG_URI``, as rmw_zenoh reads it, gives the rest of the
    configuration.
    """
    import zenoh

    uri = os.environ.get("ZENOH_SESSION_CONFIG_URI")
    config = zenoh.Config.from_file(uri) if uri else zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    if not uri:
        config.insert_json5("listen/endpoints", "[]")
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("scouting/gossip/enabled", "false")
    # transient local's cache orders samples by time stamp
    config.insert_json5("timestamping/enabled", "true")
    # A router that does not answer is an error now, not a session that silently waits for one.
    config.insert_json5("connect/timeout_ms", str(CONNECT_TIMEOUT_MS))
    config.insert_json5("connect/exit_on_failure", "true")
    return config


class Publisher:
    """One topic's publisher: each ``publish`` puts a CDR payload with rmw_zenoh's attachment."""

    def __init__(self, node: Ros2Node, topic: str, type_name: str, qos: Qos, entity_id: int):
        import zenoh.ext

        self.topic, self.type_name, self.qos = topic, type_name, qos
        self.key = topic_key(node.domain, topic, type_name)
        self.token_key = entity_token(
            node.domain,
            node.zid,
            node.node_id,
            entity_id,
            PUBLISHER,
            node.namespace,
            node.name,
            topic,
            type_name,
            qos,
        )
        self.gid = gid(self.token_key)
        self.sequence = 0
        self._kept: deque[tuple[bytes, bytes]] = deque(maxlen=qos.depth)
        self._legacy: Any = None
        self._pub: Any = None
        self._token: Any = None
        session = node.session
        if qos.durability == "transient_local":
            self._pub = zenoh.ext.declare_advanced_publisher(
                session,
                self.key,
                cache=zenoh.ext.CacheConfig(max_samples=qos.depth),
                publisher_detection=True,
            )
            self._legacy = session.declare_queryable(f"{node.zid}/{self.key}", self._answer)
        else:
            self._pub = session.declare_publisher(self.key)
        self._token = session.liveliness().declare_token(self.token_key)

    def publish(self, payload: bytes) -> None:
        self.sequence += 1  # rmw_zenoh counts from 1
        extra = attachment(self.sequence, time.time_ns(), self.gid)
        if self._legacy is not None:
            self._kept.append((payload, extra))
        if self._pub is not None:
            self._pub.put(payload, attachment=extra)

    def _answer(self, query) -> None:
        """A querying subscriber of rmw_zenoh before Zenoh 1.2 asks ``*/<key>``: the kept samples,
        on the key."""
        for payload, extra in list(self._kept):
            try:
                query.reply(self.key, payload, attachment=extra)
            except Exception:  # noqa: BLE001 - a querier refusing the data key gets nothing
                return

    def close(self) -> None:
        """Undeclare it (again: nothing)."""
        parts, self._token, self._legacy, self._pub = (
            (self._token, self._legacy, self._pub),
            None,
            None,
            None,
        )
        for part in parts:
            if part is not None:
                part.undeclare()


class Subscription:
    """A topic's subscription: ``callback(type_name, payload)`` for each sample, on Zenoh's
    thread."""

    def __init__(
        self,
        node: Ros2Node,
        topic: str,
        type_name: str | None,
        callback: Callable[[str, bytes], None],
        qos: Qos,
        entity_id: int,
    ):
        self.topic, self.type_name = topic, type_name
        key = (
            topic_key(node.domain, topic, type_name)
            if type_name
            else f"{node.domain}/{topic.strip('/')}/*/*"
        )

        def take(sample) -> None:
            kind = type_name or _type_of(str(sample.key_expr))
            if kind is not None:
                callback(kind, sample.payload.to_bytes())

        import zenoh

        # Another node's samples only: this node's own /joint_states is not the robot's.
        self._sub: Any = node.session.declare_subscriber(
            key, take, allowed_origin=zenoh.Locality.REMOTE
        )
        self._token: Any = None
        if type_name:  # a subscription of any type announces none: ROS's graph has no such entity
            self._token = node.session.liveliness().declare_token(
                entity_token(
                    node.domain,
                    node.zid,
                    node.node_id,
                    entity_id,
                    SUBSCRIPTION,
                    node.namespace,
                    node.name,
                    topic,
                    type_name,
                    qos,
                )
            )

    def close(self) -> None:
        """Undeclare it (again: nothing)."""
        parts, self._token, self._sub = (self._token, self._sub), None, None
        for part in parts:
            if part is not None:
                part.undeclare()


def _type_of(key: str) -> str | None:
    """The ROS type a data key names (its second to last chunk)."""
    parts = key.split("/")
    try:
        return ros_name(parts[-2]) if len(parts) >= 4 else None
    except ValueError:
        return None


class Ros2Node:
    """A ROS 2 node on a Zenoh session, with its publishers and subscriptions; close it (or use
    ``with``).

    Parameters
    ----------
    endpoint : str
        The Zenoh router (or peer) to connect to, e.g. ``tcp/127.0.0.1:7447``.
    domain : int
        The ROS domain id: every key starts with it.
    name, namespace : str
        The node's name and namespace, as ``ros2 node list`` shows them.
    """

    def __init__(
        self, endpoint: str, domain: int = 0, name: str = "spiralkit", namespace: str = "/"
    ):
        import zenoh

        self.endpoint, self.domain, self.name, self.namespace = (
            check_endpoint(endpoint),
            domain,
            name,
            namespace,
        )
        try:
            self.session = zenoh.open(session_config(self.endpoint))
        except zenoh.ZError as exc:
            why = (
                "nothing answered" if "Unable to connect" in str(exc) else str(exc).splitlines()[0]
            )
            raise Ros2Error(
                f"cannot join the ROS 2 graph at {endpoint}: {why}",
                field="`ros2`",
                hint="start the router (ros2 run rmw_zenoh_cpp rmw_zenohd) or check its address",
            ) from None
        self.zid = str(self.session.zid())
        self.node_id = 0  # rmw_zenoh numbers a context's node and entities from one counter
        self._next_id = 1
        self._parts: list[Publisher | Subscription] = []
        self._lock = threading.Lock()
        self._token = self.session.liveliness().declare_token(
            node_token(domain, self.zid, self.node_id, namespace, name)
        )

    def _entity_id(self) -> int:
        with self._lock:
            self._next_id += 1
            return self._next_id - 1

    def publisher(self, topic: str, type_name: str, qos: Qos = Qos()) -> Publisher:
        pub = Publisher(self, topic, type_name, qos, self._entity_id())
        self._parts.append(pub)
        return pub

    def subscribe(
        self,
        topic: str,
        type_name: str | None,
        callback: Callable[[str, bytes], None],
        qos: Qos = Qos(),
    ) -> Subscription:
        """Subscribe to ``topic``; ``type_name`` None takes whatever type is published on it."""
        sub = Subscription(self, topic, type_name, callback, qos, self._entity_id())
        self._parts.append(sub)
        return sub

    def graph(self, timeout_s: float = 1.0) -> list[Entity]:
        """Every entity the domain's liveliness tokens announce now, this node's own among them."""
        entities = []
        for reply in self.session.liveliness().get(
            f"{ADMIN_SPACE}/{self.domain}/**", timeout=timeout_s
        ):
            if reply.ok is not None:
                entity = parse_token(str(reply.ok.key_expr))
                if entity is not None:
                    entities.append(entity)
        return entities

    def close(self) -> None:
        for part in reversed(self._parts):
            part.close()
        self._parts.clear()
        self._token.undeclare()
        self.session.close()

    def __enter__(self) -> Ros2Node:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
