#!/usr/bin/env python3
"""An independent ROS 2 side for sfco-edge's rmw_zenoh support, for the tests.

It uses Python `rosbags` (its own CDR codec and RIHS01 hashes) and `eclipse-zenoh`, and
rebuilds rmw_zenoh's key formats from rmw_zenoh's docs/design.md, sharing no code with
the edge.

  ros2_oracle.py check              exit 0 when rosbags and zenoh import
  ros2_oracle.py hashes             {type: RIHS01 hash} of every type the edge uses
  ros2_oracle.py encode             rosbags-made samples: [{type, hex, value}]
  ros2_oracle.py decode TYPE HEX    the CDR message decoded by rosbags, as JSON
  ros2_oracle.py robot --connect ENDPOINT [--domain N] [--timeout S]
                                    play a small scripted robot as an rmw_zenoh node:
                                    publish task, detections and waypoints, follow the
                                    PoseStamped goals, print what happened as JSON
                                    (the task goes with the labelled attachment of
                                    rmw_zenoh Jazzy 0.2.0-0.2.3)

Needs: pip install rosbags eclipse-zenoh==1.10.2
"""

import argparse
import json
import math
import struct
import sys
import time

# vision_msgs 4.x (Humble and later): the field lines of its .msg files.
VISION_MSGS = {
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": (
        "ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n"
    ),
    "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size\n",
    "vision_msgs/msg/Detection3D": (
        "std_msgs/Header header\nObjectHypothesisWithPose[] results\n"
        "BoundingBox3D bbox\nstring id\n"
    ),
    "vision_msgs/msg/Detection3DArray": "std_msgs/Header header\nDetection3D[] detections\n",
}

TOP_TYPES = [
    "vision_msgs/msg/Detection3DArray",
    "geometry_msgs/msg/PoseArray",
    "geometry_msgs/msg/PoseStamped",
    "std_msgs/msg/String",
]
ALL_TYPES = TOP_TYPES + [
    "builtin_interfaces/msg/Time",
    "std_msgs/msg/Header",
    "geometry_msgs/msg/Point",
    "geometry_msgs/msg/Vector3",
    "geometry_msgs/msg/Quaternion",
    "geometry_msgs/msg/Pose",
    "geometry_msgs/msg/PoseWithCovariance",
    "vision_msgs/msg/ObjectHypothesis",
    "vision_msgs/msg/ObjectHypothesisWithPose",
    "vision_msgs/msg/BoundingBox3D",
    "vision_msgs/msg/Detection3D",
    "diagnostic_msgs/msg/DiagnosticArray",
    "diagnostic_msgs/msg/DiagnosticStatus",
    "diagnostic_msgs/msg/KeyValue",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/Twist",
    "geometry_msgs/msg/TwistWithCovariance",
    "action_msgs/msg/GoalStatusArray",
    "action_msgs/msg/GoalStatus",
    "action_msgs/msg/GoalInfo",
    "unique_identifier_msgs/msg/UUID",
    "tf2_msgs/msg/TFMessage",
    "geometry_msgs/msg/TransformStamped",
    "geometry_msgs/msg/Transform",
]


def store():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in VISION_MSGS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


def to_json(obj):
    """A rosbags message as plain JSON values."""
    import numpy as np

    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [to_json(x) for x in obj]
    if hasattr(obj, "__dataclass_fields__"):
        return {k: to_json(getattr(obj, k)) for k in obj.__dataclass_fields__ if k != "__msgtype__"}
    if hasattr(obj, "item"):
        return obj.item()
    return str(obj)


class Msgs:
    """Builds rosbags messages."""

    def __init__(self, ts):
        self.ts = ts
        self.t = ts.types

    def time(self, ns):
        return self.t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)

    def header(self, ns, frame):
        return self.t["std_msgs/msg/Header"](stamp=self.time(ns), frame_id=frame)

    def pose(self, p, yaw=0.0):
        T = self.t
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=T["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
            ),
        )

    def detections(self, ns, frame, objects):
        """objects: [(label, score, (x, y, z), track_id)], each with two hypotheses (the
        labelled one best)."""
        import numpy as np

        T = self.t
        dets = []
        for label, score, p, track in objects:
            hyps = [
                T["vision_msgs/msg/ObjectHypothesisWithPose"](
                    hypothesis=T["vision_msgs/msg/ObjectHypothesis"](class_id=cid, score=s),
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](
                        pose=self.pose(p), covariance=np.zeros(36, dtype=np.float64)
                    ),
                )
                for cid, s in (("clutter", score / 2), (label, score))
            ]
            dets.append(
                T["vision_msgs/msg/Detection3D"](
                    header=self.header(ns, frame),
                    results=hyps,
                    bbox=T["vision_msgs/msg/BoundingBox3D"](
                        center=self.pose(p),
                        size=T["geometry_msgs/msg/Vector3"](x=0.5, y=0.5, z=0.5),
                    ),
                    id=track,
                )
            )
        return T["vision_msgs/msg/Detection3DArray"](header=self.header(ns, frame), detections=dets)

    def poses(self, ns, frame, poses):
        return self.t["geometry_msgs/msg/PoseArray"](
            header=self.header(ns, frame), poses=[self.pose(p, yaw) for p, yaw in poses]
        )

    def string(self, s):
        return self.t["std_msgs/msg/String"](data=s)

    def cdr(self, msg):
        return bytes(self.ts.serialize_cdr(msg, msg.__msgtype__))


# -- rmw_zenoh's keys (docs/design.md) ------------------------------------------------------

def dds_name(t):
    pkg, kind, name = t.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def topic_key(domain, fq_topic, t, ts):
    return f"{domain}/{fq_topic.lstrip('/')}/{dds_name(t)}/{ts.hash_rihs01(t)}"


def mangle(name):
    return name.replace("/", "%") if name else "%"


def entity_token(domain, zid, entity, kind, node, fq_topic, t, ts):
    return (
        f"@ros2_lv/{domain}/{zid}/0/{entity}/{kind}/%/%/{node}/{mangle(fq_topic)}/"
        f"{dds_name(t)}/{ts.hash_rihs01(t)}/::,10:,:,:,,"
    )


def attachment(seq, gid):
    return struct.pack("<qqB", seq, time.time_ns(), 16) + gid


def legacy_attachment(seq, gid):
    """The labelled attachment of rmw_zenoh Jazzy 0.2.0-0.2.3: each value after its name,
    strings and the GID with a length byte (zenoh-ext serialization), integers as i64 LE."""

    def label(text):
        return bytes([len(text)]) + text.encode()

    return (
        label("sequence_number") + struct.pack("<q", seq)
        + label("source_timestamp") + struct.pack("<q", time.time_ns())
        + label("source_gid") + bytes([16]) + gid
    )


def parse_attachment(b):
    if b is None:
        return None
    b = bytes(b)
    if len(b) != 33 or b[16] != 16:
        return {"bad": len(b)}
    seq, stamp = struct.unpack("<qq", b[:16])
    return {"seq": seq, "stamp_ns": stamp, "gid": b[17:].hex()}


# -- commands ------------------------------------------------------------------------------

def cmd_hashes(_):
    ts = store()
    print(json.dumps({t: ts.hash_rihs01(t) for t in ALL_TYPES}))


def cmd_encode(_):
    ts = store()
    m = Msgs(ts)
    ns = 1_765_650_000_123_456_789
    objects = [("couch", 0.87, (2.1, 0.4, -0.3), "t1"), ("fridge", 0.5, (-1.0, -2.0, 0.5), "")]
    samples = [
        # The task first: it starts the episode the observations belong to.
        {
            "type": "std_msgs/msg/String",
            "hex": m.cdr(m.string("Walk past the sofa and stop at the fridge.")).hex(),
            "value": {"data": "Walk past the sofa and stop at the fridge."},
        },
        {
            "type": "vision_msgs/msg/Detection3DArray",
            "hex": m.cdr(m.detections(ns, "base_link", objects)).hex(),
            "value": {"stamp_ns": ns, "frame": "base_link", "objects": objects},
        },
        {
            "type": "geometry_msgs/msg/PoseArray",
            "hex": m.cdr(m.poses(ns, "base_link", [((1.8, -0.2, 0.0), -0.11), ((0.1, 2.4, 0.9), 1.53)])).hex(),
            "value": {"stamp_ns": ns, "poses": [[1.8, -0.2, 0.0, -0.11], [0.1, 2.4, 0.9, 1.53]]},
        },
    ]
    print(json.dumps(samples))


def cmd_decode(a):
    ts = store()
    msg = ts.deserialize_cdr(bytes.fromhex(a.hex), a.type)
    print(json.dumps(to_json(msg)))


# A small world: waypoints on a floor, objects around them (x forward at the start).
WAYPOINTS = [(0.0, 0.0), (2.0, 0.0), (4.0, 0.0), (4.0, 2.0), (6.0, 0.0), (2.0, 2.0), (6.0, 2.0)]
OBJECTS = [
    ("table", (2.5, 1.0, 0.0)),
    ("sofa", (6.5, 0.8, 0.0)),
    ("door", (4.5, 2.8, 1.0)),
    ("lamp", (0.5, -1.0, 0.5)),
    ("plant", (6.8, 2.6, 0.0)),
]


def rel(p, at, yaw):
    dx, dy = p[0] - at[0], p[1] - at[1]
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * dx + s * dy, -s * dx + c * dy)


def cmd_robot(a):
    import zenoh

    ts = store()
    m = Msgs(ts)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([a.connect]))
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    deadline = time.time() + a.timeout
    d = a.domain
    zid = str(session.info.zid())
    node = "python_robot"
    topics = {
        "task": ("/sfco/task", "std_msgs/msg/String"),
        "detections": ("/sfco/detections", "vision_msgs/msg/Detection3DArray"),
        "waypoints": ("/sfco/waypoints", "geometry_msgs/msg/PoseArray"),
        "goal": ("/goal_pose", "geometry_msgs/msg/PoseStamped"),
        "status": ("/sfco/status", "std_msgs/msg/String"),
    }
    tokens = [session.liveliness().declare_token(f"@ros2_lv/{d}/{zid}/0/0/NN/%/%/{node}")]
    pubs = {}
    for i, name in enumerate(("task", "detections", "waypoints"), start=1):
        fq, t = topics[name]
        tokens.append(session.liveliness().declare_token(entity_token(d, zid, i, "MP", node, fq, t, ts)))
        gid = bytes((i * 17 + k) % 256 for k in range(16))
        pubs[name] = [session.declare_publisher(topic_key(d, fq, t, ts)), gid, 0]

    def put(name, payload, legacy=False):
        p = pubs[name]
        p[2] += 1
        make = legacy_attachment if legacy else attachment
        p[0].put(payload, attachment=make(p[2], p[1]))

    goals = session.declare_subscriber(topic_key(d, *topics["goal"], ts))
    status = session.declare_subscriber(topic_key(d, *topics["status"], ts))
    for i, name in enumerate(("goal", "status"), start=4):
        fq, t = topics[name]
        tokens.append(session.liveliness().declare_token(entity_token(d, zid, i, "MS", node, fq, t, ts)))

    # Wait for the edge: its node token and its subscription to the waypoints.
    want_sub = (
        f"/MS/%/%/sfco_edge/{mangle(topics['waypoints'][0])}/"
        f"{dds_name(topics['waypoints'][1])}/{ts.hash_rihs01(topics['waypoints'][1])}/"
    )
    seen = []
    while time.time() < deadline:
        seen = sorted(str(r.ok.key_expr) for r in session.liveliness().get(f"@ros2_lv/{d}/**") if r.ok)
        if any(want_sub in k for k in seen) and any(k.endswith("/NN/%/%/sfco_edge") for k in seen):
            break
        time.sleep(0.1)
    else:
        print(json.dumps({"error": "no sfco_edge node on the graph", "tokens": seen}))
        return 1

    task = "Walk past the table and stop at the sofa."
    # The task carries an older rmw_zenoh's attachment: the edge must still take it (it
    # counts it), or no episode starts.
    put("task", m.cdr(m.string(task)), legacy=True)
    # Noise the edge must drop and count: bytes that are not CDR, a wrong frame.
    put("detections", b"\x00\x01\x00\x00\xff\xff\xff\x7f")
    put("waypoints", m.cdr(m.poses(1, "map", [((1.0, 0.0, 0.0), 0.0)])))

    at, yaw = 0, 0.0
    path = [0]
    out_goals = []
    stopped = False
    ns = time.time_ns()
    for step in range(12):
        ns = max(time.time_ns(), ns + 1)
        here = WAYPOINTS[at]
        objs = []
        for i, (label, p) in enumerate(OBJECTS):
            x, y = rel(p, here, yaw)
            if math.hypot(x, y) < 6.0:
                objs.append((label, 0.9, (x, y, p[2]), f"obj{i}"))
        nbrs = []
        for j, w in enumerate(WAYPOINTS):
            if j != at and math.dist(w, here) < 2.5:
                x, y = rel(w, here, yaw)
                nbrs.append((j, (x, y, 0.0), math.atan2(y, x)))
        det_b = m.cdr(m.detections(ns, "base_link", objs))
        wp_b = m.cdr(m.poses(ns, "base_link", [(p, t) for _, p, t in nbrs]))
        goal = None
        step_deadline = time.time() + 20
        while goal is None and time.time() < min(deadline, step_deadline):
            put("detections", det_b)
            put("waypoints", wp_b)
            until = time.time() + 2.0
            while time.time() < until:
                s = goals.try_recv()
                if s is None:
                    time.sleep(0.005)
                    continue
                g = ts.deserialize_cdr(bytes(s.payload.to_bytes()), "geometry_msgs/msg/PoseStamped")
                stamp = g.header.stamp.sec * 10**9 + g.header.stamp.nanosec
                if stamp == ns:
                    goal = (g, parse_attachment(s.attachment))
                    break
        if goal is None:
            print(json.dumps({"error": f"no goal for step {step}", "goals": out_goals}))
            return 1
        g, att = goal
        p = (g.pose.position.x, g.pose.position.y, g.pose.position.z)
        q = (g.pose.orientation.x, g.pose.orientation.y, g.pose.orientation.z, g.pose.orientation.w)
        rec = {"step": step, "frame": g.header.frame_id, "position": p, "orientation": q, "attachment": att}
        if math.hypot(*p) < 1e-9:
            rec["kind"] = "stop"
            out_goals.append(rec)
            stopped = True
            break
        match = [n for n in nbrs if math.dist(n[1], p) < 1e-9]
        if not match:
            rec["kind"] = "unknown"
            out_goals.append(rec)
            break
        j, _, turn = match[0]
        rec["kind"] = "move"
        rec["to"] = j
        rec["yaw_matches"] = abs(math.atan2(2 * q[3] * q[2], 1 - 2 * q[2] * q[2]) - turn) < 1e-9
        out_goals.append(rec)
        at, yaw = j, yaw + turn
        path.append(j)

    # The final report on the status topic.
    report = None
    statuses = 0
    until = time.time() + 5
    while time.time() < until and report is None:
        s = status.try_recv()
        if s is None:
            time.sleep(0.01)
            continue
        statuses += 1
        v = json.loads(ts.deserialize_cdr(bytes(s.payload.to_bytes()), "std_msgs/msg/String").data)
        if v.get("kind") == "report":
            report = v["report"]
    print(json.dumps({
        "goals": out_goals,
        "path": path,
        "stopped": stopped,
        "tokens": seen,
        "statuses": statuses,
        "report": report,
    }))
    for t in tokens:
        t.undeclare()
    session.close()
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("check")
    sub.add_parser("hashes")
    sub.add_parser("encode")
    dp = sub.add_parser("decode")
    dp.add_argument("type")
    dp.add_argument("hex")
    rp = sub.add_parser("robot")
    rp.add_argument("--connect", required=True)
    rp.add_argument("--domain", type=int, default=0)
    rp.add_argument("--timeout", type=float, default=60.0)
    a = ap.parse_args()
    if a.cmd == "check":
        missing = []
        for mod in ("rosbags", "zenoh", "numpy"):
            try:
                __import__(mod)
            except ImportError:
                missing.append(mod)
        if missing:
            print("missing python modules: " + ", ".join(missing), file=sys.stderr)
            return 3
        return 0
    return {"hashes": cmd_hashes, "encode": cmd_encode, "decode": cmd_decode, "robot": cmd_robot}[a.cmd](a) or 0


if __name__ == "__main__":
    sys.exit(main())
