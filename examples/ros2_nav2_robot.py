#!/usr/bin/env python3
"""A Nav2 robot for `sfco-edge --ros2`, on one Matterport3D scan's navigation graph.

It plays, as an rmw_zenoh ROS 2 node, what a robot running Nav2 puts on the wire: the
task, odometry, detections, waypoints (and optionally scene captions) in; PoseStamped
goals on `/goal_pose` out; Nav2's `navigate_to_pose` goal status and cancel service.
It is written only against rmw_zenoh's wire format (docs/design.md of rmw_zenoh: key
expressions, liveliness tokens, the publication attachment) and standard ROS 2
messages, with Python `rosbags` for CDR and RIHS01 type hashes: it shares no code with
the edge, nor with `scripts/ros2_oracle.py`.

The world: the robot stands on a viewpoint of the scan's graph
(`$SFCO_DATA/mp3d/connectivity/<scan>_connectivity.json`) and plays the first
`--episodes` R2R val-seen episodes of the scan (instruction 0 of each, from `path[0]`
facing `heading`). It drives each episode until the edge stops it; it does not score.

  python3 examples/ros2_nav2_robot.py --connect tcp/127.0.0.1:7447 [--episodes 5]
      [--scan SCAN] [--speed 2.0] [--domain 0] [--timeout 120] [--data DIR] [--no-scene]

Test modes (for the Rust tests):
  --hold-first-goal      accept the first move goal and never finish it; 1 s later send
                         the next episode's task: the edge must cancel the goal through
                         the cancel service (exit 1 with a JSON error if no cancel comes
                         in 10 s); then play the next episode normally
  --drive-s S            every move takes S seconds (odometry at 10 Hz meanwhile)
  --quiet-after-first-move S2
                         after the first move arrives, publish nothing for S2 seconds
                         standing still, then end (exit 0)
  --diagnostics          record the edge's /diagnostics statuses with the robot's phase
                         (driving, standing, idle)

Output: ONE JSON object on stdout at the end, logs on stderr:
  {"scan", "episodes": [{"episode", "instruction", "goals", "moves", "aborted",
   "stopped", "report", "path", "goal_ids", ("held": uuid), ("quiet_end": true)}],
   "cancels": [{"t", "uuid", "stamp_ns", "matched", "running", "return_code"}],
   "diagnostics": [{"t", "phase", "level", "message"}], "tokens": [liveliness keys seen
   at start], "held_goal": uuid hex or null, "warnings": [...]}
and on failure the same with an "error" field, exit status 1.

What it publishes (frames REP-105, axes REP-103: x forward, y left, yaw left positive):
- `/sfco/task` std_msgs/String, JSON {"instruction", "episode": "<path_id>_0", "kind"};
- `/odom` nav_msgs/Odometry (frame `odom` = the pose the session's first episode started
  at; child `base_link`): once at each episode start, at 10 Hz while driving, once on
  arrival. Between episodes the robot is carried to the next episode's start (as the
  benchmark places it), so odometry jumps there; the robot's clock never goes back;
- at each stop, stamped after the arrival: `/sfco/scene` (std_msgs/String, the edge's
  SceneText JSON, unless --no-scene), then `/sfco/detections`
  (vision_msgs/Detection3DArray) and `/sfco/waypoints` (geometry_msgs/PoseArray), frame
  `base_link`. Waypoints: the viewpoint's graph neighbours (unobstructed, included)
  within 5 m, each at its position in base_link facing the way the robot would drive.
  Detections: the REVERIE boxes annotated at the viewpoint
  (`$SFCO_DATA/reverie/bbox/<scan>.json`): the label is the raw Matterport name, the
  track id the object id, the bearing and elevation those of the box centre in its view
  (views 30 degrees apart, 60 degree vertical field of view, 640x480); the boxes carry no
  depth, so every object is put at OBJECT_RANGE_M (REVERIE annotates objects within
  about 3 m), score from the box's size. The scene text: the BLIP caption
  (`$SFCO_DATA/captions/<scan>.json`) of the level view nearest the heading and of the
  one nearest each waypoint's direction, and the detections' labels within half a field
  of view of each waypoint's direction;
- `/navigate_to_pose/_action/status` action_msgs/GoalStatusArray: each goal gets a fresh
  UUID, EXECUTING, then SUCCEEDED / ABORTED / CANCELED; the last 8 goals are kept;
- the `/navigate_to_pose/_action/cancel_goal` service (action_msgs/srv/CancelGoal), a
  queryable: the reply carries the response CDR and the query's attachment.

Goals: a goal at the robot's odometry pose (1 cm) is a stop (the episode ends; the edge's
report is awaited on `/sfco/status` for 5 s); any other goal is the offered waypoint
nearest it (0.3 m, in the base frame of the offer, the latest offer first), else it is
unreachable: ABORTED, the robot stays.

Needs: pip install rosbags eclipse-zenoh==1.10.2   (and the data: env SFCO_DATA)
"""

import argparse
import hashlib
import json
import math
import os
import struct
import sys
import time
import uuid

import numpy as np

# -- constants -----------------------------------------------------------------------------

NODE = "nav2_robot"
EDGE_NODE = "sfco_edge"
BASE_FRAME = "base_link"
ODOM_FRAME = "odom"

# The topics (fully qualified) and their types; the edge's defaults (ros2/src/lib.rs).
TOPICS = {
    "task": ("/sfco/task", "std_msgs/msg/String"),
    "odom": ("/odom", "nav_msgs/msg/Odometry"),
    "scene": ("/sfco/scene", "std_msgs/msg/String"),
    "detections": ("/sfco/detections", "vision_msgs/msg/Detection3DArray"),
    "waypoints": ("/sfco/waypoints", "geometry_msgs/msg/PoseArray"),
    "goal_status": ("/navigate_to_pose/_action/status", "action_msgs/msg/GoalStatusArray"),
    "goal": ("/goal_pose", "geometry_msgs/msg/PoseStamped"),
    "status": ("/sfco/status", "std_msgs/msg/String"),
    "diagnostics": ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
}
PUBLISHED = ("task", "odom", "scene", "detections", "waypoints", "goal_status")

# Nav2's cancel service. rosbags has no service types: the hash is Jazzy's of
# action_msgs/srv/CancelGoal, and the request and response are registered as messages of
# the same fields under names of our own (CDR does not carry the name).
CANCEL_SERVICE = "/navigate_to_pose/_action/cancel_goal"
CANCEL_DDS_TYPE = "action_msgs::srv::dds_::CancelGoal_"
CANCEL_HASH = "RIHS01_573d8b0a534451d7bc2ac8c5ffde8ac14b8593b7001175d0cd6516dcbeb8689a"
CANCEL_REQUEST = "sfco_nav2_robot/msg/CancelGoalRequest"
CANCEL_RESPONSE = "sfco_nav2_robot/msg/CancelGoalResponse"
SERVICE_MSGS = {
    CANCEL_REQUEST: "action_msgs/GoalInfo goal_info\n",
    CANCEL_RESPONSE: "int8 return_code\naction_msgs/GoalInfo[] goals_canceling\n",
}
ERROR_NONE, ERROR_GOAL_TERMINATED = 0, 3

# action_msgs/msg/GoalStatus states.
EXECUTING, SUCCEEDED, CANCELED, ABORTED = 2, 4, 5, 6
GOALS_KEPT = 8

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

# rmw_zenoh's QoS field of a token: reliable, volatile, keep-last 10.
QOS = "::,10:,:,:,,"

WAYPOINT_RANGE_M = 5.0  # neighbours offered within this distance
STOP_MATCH_M = 0.01  # a goal this close to the robot's odometry pose is a stop
GOAL_MATCH_M = 0.3  # a goal this close to an offered waypoint is a move there
OFFERS_KEPT = 16
ODOM_PERIOD_S = 0.1  # 10 Hz while driving
RESEND_S = 3.0  # an observation with no goal after this long is sent again
REPORT_WAIT_S = 5.0
CANCEL_WAIT_S = 10.0
HOLD_TASK_AFTER_S = 1.0

# The panoramas' views (the simulator's convention, see the data's README).
VIEW_STEP_DEG = 30.0
VFOV_DEG = 60.0
IMAGE_W, IMAGE_H = 640, 480
FOCAL_PX = (IMAGE_H / 2) / math.tan(math.radians(VFOV_DEG / 2))
HALF_HFOV = math.atan((IMAGE_W / 2) / FOCAL_PX)
OBJECT_RANGE_M = 2.0  # boxes have no depth; REVERIE annotates objects within ~3 m
MAX_OBJECTS = 64
MAX_CAPTION_BYTES = 512


def log(*a):
    print("[nav2_robot]", *a, file=sys.stderr, flush=True)


# -- types (rosbags) -----------------------------------------------------------------------

def typestore():
    """Jazzy's types, plus vision_msgs and the cancel service's request and response."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in {**VISION_MSGS, **SERVICE_MSGS}.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


class Msgs:
    """Builds rosbags messages and their CDR bytes."""

    def __init__(self, ts):
        self.ts = ts
        self.T = ts.types

    def cdr(self, msg):
        return bytes(self.ts.serialize_cdr(msg, msg.__msgtype__))

    def decode(self, payload, type_name):
        return self.ts.deserialize_cdr(bytes(payload), type_name)

    def time(self, ns):
        return self.T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)

    def header(self, ns, frame):
        return self.T["std_msgs/msg/Header"](stamp=self.time(ns), frame_id=frame)

    def vec3(self, v):
        return self.T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def pose(self, p, yaw=0.0):
        T = self.T
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=T["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
            ),
        )

    def string(self, text):
        return self.T["std_msgs/msg/String"](data=text)

    def odometry(self, ns, p, yaw, speed=0.0):
        T = self.T
        return T["nav_msgs/msg/Odometry"](
            header=self.header(ns, ODOM_FRAME),
            child_frame_id=BASE_FRAME,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=self.pose(p, yaw), covariance=np.zeros(36, dtype=np.float64)
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](
                    linear=self.vec3((speed, 0.0, 0.0)), angular=self.vec3((0.0, 0.0, 0.0))
                ),
                covariance=np.zeros(36, dtype=np.float64),
            ),
        )

    def detections(self, ns, objects):
        """objects: [(label, score, (x, y, z) in base_link, track id)]."""
        T = self.T
        dets = []
        for label, score, p, track in objects:
            hyp = T["vision_msgs/msg/ObjectHypothesisWithPose"](
                hypothesis=T["vision_msgs/msg/ObjectHypothesis"](class_id=label, score=score),
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=self.pose(p), covariance=np.zeros(36, dtype=np.float64)
                ),
            )
            dets.append(
                T["vision_msgs/msg/Detection3D"](
                    header=self.header(ns, BASE_FRAME),
                    results=[hyp],
                    bbox=T["vision_msgs/msg/BoundingBox3D"](
                        center=self.pose(p), size=self.vec3((0.5, 0.5, 0.5))
                    ),
                    id=track,
                )
            )
        return T["vision_msgs/msg/Detection3DArray"](
            header=self.header(ns, BASE_FRAME), detections=dets
        )

    def pose_array(self, ns, poses):
        return self.T["geometry_msgs/msg/PoseArray"](
            header=self.header(ns, BASE_FRAME), poses=[self.pose(p, yaw) for p, yaw in poses]
        )

    def goal_info(self, uid, ns):
        T = self.T
        return T["action_msgs/msg/GoalInfo"](
            goal_id=T["unique_identifier_msgs/msg/UUID"](
                uuid=np.frombuffer(uid, dtype=np.uint8).copy()
            ),
            stamp=self.time(ns),
        )

    def goal_status_array(self, goals):
        """goals: [{"uuid": bytes, "accepted_ns": int, "status": int}]."""
        T = self.T
        return T["action_msgs/msg/GoalStatusArray"](
            status_list=[
                T["action_msgs/msg/GoalStatus"](
                    goal_info=self.goal_info(g["uuid"], g["accepted_ns"]), status=g["status"]
                )
                for g in goals
            ]
        )

    def cancel_response(self, code, canceling):
        """canceling: [(uuid bytes, accepted ns)]."""
        return self.T[CANCEL_RESPONSE](
            return_code=code, goals_canceling=[self.goal_info(u, ns) for u, ns in canceling]
        )


def stamp_ns(t):
    return int(t.sec) * 10**9 + int(t.nanosec)


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


# -- rmw_zenoh's keys (rmw_zenoh docs/design.md) -------------------------------------------

def dds_name(type_name):
    pkg, kind, name = type_name.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def mangle(name):
    return name.replace("/", "%") if name else "%"


def topic_key(domain, fq_topic, dds_type, type_hash):
    """`<domain>/<topic without the leading slash>/<DDS type>/<type hash>`."""
    return f"{domain}/{fq_topic.lstrip('/')}/{dds_type}/{type_hash}"


def node_token(domain, zid, node):
    """`@ros2_lv/<domain>/<zid>/<node id>/<node id>/NN/<enclave>/<namespace>/<node>`."""
    return f"@ros2_lv/{domain}/{zid}/0/0/NN/%/%/{node}"


def entity_token(domain, zid, entity, kind, node, fq_topic, dds_type, type_hash):
    """A publisher (MP), subscription (MS) or service server (SS) of node 0."""
    return (
        f"@ros2_lv/{domain}/{zid}/0/{entity}/{kind}/%/%/{node}/{mangle(fq_topic)}/"
        f"{dds_type}/{type_hash}/{QOS}"
    )


def entity_gid(token):
    """A stable 16-byte GID for an entity. rmw_zenoh takes XXH3-128 of the token key; no
    reader looks inside a GID, so any hash of the token does (Python has no XXH3)."""
    return hashlib.blake2b(token.encode(), digest_size=16).digest()


def attachment(seq, gid):
    """rmw_zenoh's attachment: sequence number and source time (i64 LE), GID length, GID."""
    return struct.pack("<qqB", seq, time.time_ns(), 16) + gid


# -- the zenoh side of the node ------------------------------------------------------------

class Node:
    """One zenoh peer session holding the node `nav2_robot`: its liveliness tokens,
    publishers (each publication with rmw_zenoh's attachment), subscriptions and the
    cancel service server."""

    def __init__(self, connect, domain, ts, diagnostics):
        import zenoh

        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("connect/endpoints", json.dumps([connect]))
        conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(conf)
        self.domain = domain
        self.zid = str(self.session.info.zid())
        self.ts = ts
        self.tokens = [self.session.liveliness().declare_token(node_token(domain, self.zid, NODE))]
        self.next_entity = 1
        self.pubs = {}
        self.subs = {}
        for name in PUBLISHED:
            self.publisher(name)
        for name in ("goal", "status") + (("diagnostics",) if diagnostics else ()):
            self.subscriber(name)
        # The cancel service: a queryable on the service key, announced as a server.
        key = topic_key(domain, CANCEL_SERVICE, CANCEL_DDS_TYPE, CANCEL_HASH)
        self.cancel = self.session.declare_queryable(key, complete=True)
        self.announce("SS", CANCEL_SERVICE, CANCEL_DDS_TYPE, CANCEL_HASH)

    def announce(self, kind, fq, dds_type, type_hash):
        token = entity_token(
            self.domain, self.zid, self.next_entity, kind, NODE, fq, dds_type, type_hash
        )
        self.next_entity += 1
        self.tokens.append(self.session.liveliness().declare_token(token))
        return token

    def keys_of(self, name):
        fq, t = TOPICS[name]
        return fq, dds_name(t), self.ts.hash_rihs01(t)

    def publisher(self, name):
        fq, dds, h = self.keys_of(name)
        pub = self.session.declare_publisher(topic_key(self.domain, fq, dds, h))
        token = self.announce("MP", fq, dds, h)
        self.pubs[name] = {"pub": pub, "gid": entity_gid(token), "seq": 0}

    def subscriber(self, name):
        fq, dds, h = self.keys_of(name)
        self.subs[name] = self.session.declare_subscriber(topic_key(self.domain, fq, dds, h))
        self.announce("MS", fq, dds, h)

    def put(self, name, payload):
        p = self.pubs[name]
        p["seq"] += 1
        p["pub"].put(payload, attachment=attachment(p["seq"], p["gid"]))

    def drain(self, name):
        """Every sample received on a subscription since the last call."""
        out = []
        while True:
            s = self.subs[name].try_recv()
            if s is None:
                return out
            out.append(s)

    def queries(self):
        out = []
        while True:
            q = self.cancel.try_recv()
            if q is None:
                return out
            out.append(q)

    def graph(self):
        """Every rmw_zenoh liveliness token of the domain."""
        replies = self.session.liveliness().get(f"@ros2_lv/{self.domain}/**", timeout=2.0)
        return sorted(str(r.ok.key_expr) for r in replies if r.ok)

    def close(self):
        for t in self.tokens:
            t.undeclare()
        self.session.close()


# -- the world: one scan's graph, episodes, objects and captions ---------------------------

class World:
    def __init__(self, data, scan, episodes):
        self.data = data
        if scan is None:
            scan = self.r2r()[0]["scan"]
        self.scan = scan
        path = os.path.join(data, "mp3d", "connectivity", f"{scan}_connectivity.json")
        graph = json.load(open(path))
        self.pos = {}
        self.nbrs = {}
        for v in graph:
            if v["included"]:
                m = v["pose"]
                self.pos[v["image_id"]] = (m[3], m[7], m[11])
        for v in graph:
            if not v["included"]:
                continue
            me = v["image_id"]
            self.nbrs[me] = [
                graph[j]["image_id"]
                for j, free in enumerate(v["unobstructed"])
                if free and graph[j]["included"] and graph[j]["image_id"] != me
                and math.dist(self.pos[graph[j]["image_id"]], self.pos[me]) <= WAYPOINT_RANGE_M
            ]
        self.episodes = [
            {
                "episode": f"{e['path_id']}_0",
                "instruction": e["instructions"][0],
                "start": e["path"][0],
                "heading": e["heading"],
            }
            for e in self.r2r()
            if e["scan"] == scan
        ][:episodes]
        if not self.episodes:
            raise SystemExit(f"no R2R val-seen episode on scan {scan}")
        self.boxes = self.optional(os.path.join(data, "reverie", "bbox", f"{scan}.json"))
        self.captions = self.optional(os.path.join(data, "captions", f"{scan}.json"))

    def r2r(self):
        if not hasattr(self, "_r2r"):
            self._r2r = json.load(open(os.path.join(self.data, "r2r", "R2R_val_seen.json")))
        return self._r2r

    @staticmethod
    def optional(path):
        try:
            return json.load(open(path))
        except FileNotFoundError:
            log(f"{path} not found: going without it")
            return {}

    def objects(self, vp):
        """The objects annotated at a viewpoint: [(label, object id, world yaw, elevation,
        score)], from each one's largest box among the level views (else any view)."""
        out = []
        for oid, o in self.boxes.get(vp, {}).items():
            views = list(zip(o.get("visible_pos", []), o.get("bbox2d", [])))
            if not views or not o.get("name"):
                continue
            level = [v for v in views if 12 <= v[0] < 24]
            view, (x, y, w, h) = max(level or views, key=lambda v: v[1][2] * v[1][3])
            # The box centre's angles off the view's axis (right and up positive).
            right = math.atan((x + w / 2 - IMAGE_W / 2) / FOCAL_PX)
            up = math.atan((IMAGE_H / 2 - (y + h / 2)) / FOCAL_PX)
            heading = math.radians((view % 12) * VIEW_STEP_DEG) + right
            elevation = math.radians((view // 12 - 1) * VIEW_STEP_DEG) + up
            # Simulator heading (from +y, clockwise) to a REP-103 yaw (from +x, left).
            yaw = math.pi / 2 - heading
            score = 0.5 + 0.45 * min(1.0, (w * h) / (0.25 * IMAGE_W * IMAGE_H))
            out.append((o["name"], oid, yaw, elevation, round(score, 3)))
        out.sort(key=lambda o: -o[4])
        return out[:MAX_OBJECTS]

    def caption(self, vp, yaw):
        """The caption of the level view nearest the world yaw, if any."""
        views = self.captions.get(vp)
        if not views:
            return None
        heading = math.degrees(math.pi / 2 - yaw) % 360
        k = 12 + int(round(heading / VIEW_STEP_DEG)) % 12
        cap = (views.get(str(k)) or {}).get("global_cap")
        if not cap:
            return None
        return cap.encode()[:MAX_CAPTION_BYTES].decode(errors="ignore")


# -- the robot -----------------------------------------------------------------------------

class Failure(Exception):
    pass


class Robot:
    def __init__(self, args, world, node, msgs):
        self.a = args
        self.world = world
        self.node = node
        self.m = msgs
        self.t0 = time.time()
        self.deadline = self.t0 + args.timeout
        self.last_ns = 0
        self.phase = "idle"
        # True pose: the viewpoint stood on (or driven from) and the world pose.
        self.at = None
        self.p = (0.0, 0.0, 0.0)
        self.yaw = 0.0
        self.origin = None  # (position, yaw) of the odom frame in the world
        self.offers = []  # [{"odom": (p, yaw), "waypoints": [(vp, base position)]}]
        self.goals = []  # the status array: the last GOALS_KEPT goals
        self.running = None  # the goal under way: {"uuid", "accepted_ns", ...}
        self.drive = None  # the move under way: (from vp, to vp, from p, to p, t0, duration)
        self.goal_queue = []
        self.reports = {}
        self.cancels = []
        self.diagnostics = []
        self.warnings = []
        self.moves_done = 0
        self.held_goal = None
        self.records = []
        self.played = set()  # episodes whose task we sent and whose play is over
        self.current = None  # the episode of the last task sent, and its goals so far
        self.current_goals = 0

    # -- clock and frames

    def clock(self):
        """The robot clock (ns): the system time, never going back."""
        self.last_ns = max(time.time_ns(), self.last_ns + 1)
        return self.last_ns

    def to_odom(self, p, yaw):
        (o, oyaw) = self.origin
        c, s = math.cos(oyaw), math.sin(oyaw)
        d = (p[0] - o[0], p[1] - o[1], p[2] - o[2])
        return (c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]), wrap(yaw - oyaw)

    @staticmethod
    def to_base(q, at_p, at_yaw):
        """A point of some frame in the base frame of a pose (at_p, at_yaw) of that frame."""
        c, s = math.cos(at_yaw), math.sin(at_yaw)
        d = (q[0] - at_p[0], q[1] - at_p[1], q[2] - at_p[2])
        return (c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2])

    def odom_pose(self):
        return self.to_odom(self.p, self.yaw)

    # -- incoming: goals, status lines, diagnostics, cancel requests

    def pump(self):
        for s in self.node.drain("goal"):
            try:
                self.goal_queue.append(self.m.decode(s.payload.to_bytes(), TOPICS["goal"][1]))
                self.current_goals += 1
            except Exception as e:  # noqa: BLE001 - a bad goal is logged, not fatal
                self.warn(f"goal that does not decode: {e}")
        for s in self.node.drain("status"):
            try:
                v = json.loads(self.m.decode(s.payload.to_bytes(), TOPICS["status"][1]).data)
            except Exception as e:  # noqa: BLE001
                self.warn(f"status line that does not decode: {e}")
                continue
            if v.get("kind") == "report":
                self.on_report(v.get("report") or {})
        if "diagnostics" in self.node.subs:
            for s in self.node.drain("diagnostics"):
                try:
                    arr = self.m.decode(s.payload.to_bytes(), TOPICS["diagnostics"][1])
                except Exception as e:  # noqa: BLE001
                    self.warn(f"diagnostics that do not decode: {e}")
                    continue
                for st in arr.status:
                    self.diagnostics.append({
                        "t": round(time.time() - self.t0, 3),
                        "phase": self.phase,
                        "level": int(st.level),
                        "message": st.message,
                    })
        for q in self.node.queries():
            try:
                self.on_cancel(q)
            finally:
                q.drop()

    def on_report(self, r):
        """An episode report. The edge reports the episode a task ends, so a report may
        be of another run's episode of the same id (ended by our task): a report counts
        only for an episode we played, once the edge sent it a goal."""
        ep = r.get("episode")
        ours = ep in self.played or (ep == self.current and self.current_goals > 0)
        if not ours:
            log(f"report of {ep} ignored (not of an episode this robot played)")
            return
        self.reports[ep] = r
        log(f"report of {ep}: stop {r.get('stop')}, {r.get('steps')} steps")

    def wait(self, seconds, until=None):
        """Pumps for `seconds` or until `until()` holds; True when it held."""
        end = min(time.time() + seconds, self.deadline)
        while True:
            self.pump()
            if until is not None and until():
                return True
            if time.time() >= end:
                return False
            time.sleep(0.01)

    def warn(self, text):
        log("warning:", text)
        self.warnings.append({"t": round(time.time() - self.t0, 3), "warning": text})

    # -- goal status (Nav2's action server)

    def accept(self, kind):
        g = {"uuid": uuid.uuid4().bytes, "accepted_ns": self.clock(), "status": EXECUTING,
             "kind": kind}
        self.goals = (self.goals + [g])[-GOALS_KEPT:]
        self.running = g
        self.publish_status()
        return g

    def finish(self, g, status):
        g["status"] = status
        if self.running is g:
            self.running = None
        self.publish_status()

    def publish_status(self):
        self.node.put("goal_status", self.m.cdr(self.m.goal_status_array(self.goals)))

    def on_cancel(self, q):
        """action_msgs/srv/CancelGoal: a zero uuid cancels every goal (accepted before the
        stamp, unless it is zero too); else the goal of that uuid."""
        req = self.m.decode(q.payload.to_bytes(), CANCEL_REQUEST) if q.payload is not None else None
        uid = bytes(req.goal_info.goal_id.uuid) if req else bytes(16)
        st = stamp_ns(req.goal_info.stamp) if req else 0
        g = self.running
        everything = uid == bytes(16)
        matched = g is not None and (
            uid == g["uuid"] or (everything and (st == 0 or g["accepted_ns"] <= st))
            or (st != 0 and g["accepted_ns"] <= st)
        )
        rec = {
            "t": round(time.time() - self.t0, 3),
            "uuid": uid.hex(),
            "stamp_ns": st,
            "matched": matched,
            "running": g["uuid"].hex() if g else None,
        }
        if matched:
            self.stop_drive()
            self.publish_odometry()
            self.finish(g, CANCELED)
            code, canceling = ERROR_NONE, [(g["uuid"], g["accepted_ns"])]
        else:
            code, canceling = ERROR_GOAL_TERMINATED, []
        rec["return_code"] = code
        self.cancels.append(rec)
        log(f"cancel request {uid.hex()} (running {rec['running']}): return code {code}")
        reply = self.m.cdr(self.m.cancel_response(code, canceling))
        att = q.attachment
        q.reply(q.key_expr, reply, attachment=att.to_bytes() if att is not None else None)

    # -- odometry and driving

    def publish_odometry(self, speed=0.0):
        p, yaw = self.odom_pose()
        self.node.put("odom", self.m.cdr(self.m.odometry(self.clock(), p, yaw, speed)))

    def stop_drive(self):
        """Stops the move under way, on the nearer of its two viewpoints (the robot's
        pose stays a viewpoint of the graph)."""
        if self.drive is None:
            return
        src, dst, p0, p1, t0, dur = self.drive
        frac = 1.0 if dur <= 0 else min(1.0, (time.time() - t0) / dur)
        self.at, self.p = (dst, p1) if frac >= 0.5 else (src, p0)
        self.drive = None

    def move(self, g, target):
        """Drives to a viewpoint, odometry at 10 Hz; False when the goal was cancelled."""
        p0, p1 = self.p, self.world.pos[target]
        dist = math.dist(p0, p1)
        dur = self.a.drive_s if self.a.drive_s is not None else dist / self.a.speed
        if math.hypot(p1[0] - p0[0], p1[1] - p0[1]) > 1e-6:
            self.yaw = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
        speed = dist / dur if dur > 0 else 0.0
        t0 = time.time()
        self.drive = (self.at, target, p0, p1, t0, dur)
        self.phase = "driving"
        next_odom = t0
        while True:
            if self.running is not g:  # cancelled from pump()
                return False
            if time.time() > self.deadline:
                raise Failure(f"timeout while driving to {target}")
            frac = 1.0 if dur <= 0 else min(1.0, (time.time() - t0) / dur)
            if frac >= 1.0:
                break
            if time.time() >= next_odom:
                self.p = tuple(a + (b - a) * frac for a, b in zip(p0, p1))
                self.publish_odometry(speed)
                next_odom += ODOM_PERIOD_S
            self.pump()
            time.sleep(0.005)
        self.drive = None
        self.at, self.p = target, p1
        self.publish_odometry()
        self.finish(g, SUCCEEDED)
        return True

    # -- observations

    def observe(self, scene):
        """The observation of the viewpoint stood on, stamped now (after the arrival):
        [(topic, CDR)] in publishing order, and the offer recorded for goal matching."""
        ns = self.clock()
        odom_p, odom_yaw = self.odom_pose()
        waypoints = []
        for vp in self.world.nbrs.get(self.at, []):
            b = self.to_base(self.world.pos[vp], self.p, self.yaw)
            waypoints.append((vp, b))
        offer = {"odom": (odom_p, odom_yaw), "waypoints": waypoints}
        self.offers = (self.offers + [offer])[-OFFERS_KEPT:]
        objects = []
        for label, oid, oyaw, el, score in self.world.objects(self.at):
            b = wrap(oyaw - self.yaw)
            r = OBJECT_RANGE_M
            p = (r * math.cos(el) * math.cos(b), r * math.cos(el) * math.sin(b), r * math.sin(el))
            objects.append((label, score, p, oid))
        out = []
        if scene:
            bearings = [math.atan2(b[1], b[0]) for _, b in waypoints]
            text = {
                "stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                "ahead": self.world.caption(self.at, self.yaw),
                "waypoints": [self.world.caption(self.at, self.yaw + t) for t in bearings],
                "view_labels": [
                    sorted({o[0] for o in objects
                            if abs(wrap(math.atan2(o[2][1], o[2][0]) - t)) <= HALF_HFOV})
                    for t in bearings
                ],
            }
            out.append(("scene", self.m.cdr(self.m.string(json.dumps(text)))))
        out.append(("detections", self.m.cdr(self.m.detections(ns, objects))))
        poses = [(b, math.atan2(b[1], b[0])) for _, b in waypoints]
        out.append(("waypoints", self.m.cdr(self.m.pose_array(ns, poses))))
        log(f"at {self.at[:8]}: {len(waypoints)} waypoints, {len(objects)} objects")
        return out

    def send(self, obs):
        for topic, payload in obs:
            self.node.put(topic, payload)

    def next_goal(self, obs):
        """Waits for the next goal, sending the observation again every RESEND_S."""
        last = time.time()
        while not self.goal_queue:
            if time.time() > self.deadline:
                raise Failure(f"no goal at {self.at} before the deadline")
            if time.time() - last >= RESEND_S:
                log("no goal yet: observation sent again")
                self.send(obs)
                last = time.time()
            self.wait(0.05, until=lambda: bool(self.goal_queue))
        return self.goal_queue.pop(0)

    def classify(self, goal):
        """("stop", None), ("move", viewpoint) or ("unreachable", None)."""
        frame = goal.header.frame_id
        q = (goal.pose.position.x, goal.pose.position.y, goal.pose.position.z)
        odom_p, odom_yaw = self.odom_pose()
        if frame == BASE_FRAME:
            # The edge's open loop (no odometry taken): goals in the base frame.
            self.warn(f"goal in frame {frame!r}, not {ODOM_FRAME!r}")
            c, s = math.cos(odom_yaw), math.sin(odom_yaw)
            q = (odom_p[0] + c * q[0] - s * q[1], odom_p[1] + s * q[0] + c * q[1], odom_p[2] + q[2])
        elif frame != ODOM_FRAME:
            self.warn(f"goal in unknown frame {frame!r}: unreachable")
            return "unreachable", None, q
        if math.dist(q, odom_p) <= STOP_MATCH_M:
            return "stop", None, q
        for offer in reversed(self.offers):
            at_p, at_yaw = offer["odom"]
            b = self.to_base(q, at_p, at_yaw)
            best = min(offer["waypoints"], key=lambda w: math.dist(w[1], b), default=None)
            if best is not None and math.dist(best[1], b) <= GOAL_MATCH_M:
                return "move", best[0], q
        self.warn(f"goal {tuple(round(v, 3) for v in q)} (odom) matches no offered waypoint")
        return "unreachable", None, q

    # -- episodes

    def start_episode(self, ep):
        """Carries the robot to the episode's start; the first start is the odom origin."""
        self.at = ep["start"]
        self.p = self.world.pos[self.at]
        self.yaw = wrap(math.pi / 2 - ep["heading"])
        if self.origin is None:
            self.origin = (self.p, self.yaw)
        self.offers = []
        self.goal_queue = []

    def publish_task(self, ep):
        task = {"instruction": ep["instruction"], "episode": ep["episode"], "kind": "r2r"}
        if self.current is not None:
            self.played.add(self.current)
        self.current, self.current_goals = ep["episode"], 0
        self.node.put("task", self.m.cdr(self.m.string(json.dumps(task))))
        log(f"task {ep['episode']}: {ep['instruction'][:70]}")

    def episode(self, k, ep, task_sent):
        """Plays one episode; returns its record. Raises Failure; returns with
        rec["quiet_end"] when the quiet test mode ended the run."""
        rec = {"episode": ep["episode"], "instruction": ep["instruction"], "goals": 0,
               "moves": 0, "aborted": 0, "stopped": False, "report": None,
               "path": [ep["start"]], "goal_ids": []}
        if not task_sent:
            self.publish_task(ep)
            # The edge takes odometry only after the episode's task.
            self.wait(0.3)
        self.start_episode(ep)
        self.publish_odometry()
        while True:
            self.phase = "standing"
            obs = self.observe(scene=not self.a.no_scene)
            self.send(obs)
            goal = self.next_goal(obs)
            rec["goals"] += 1
            kind, target, q = self.classify(goal)
            if kind == "stop":
                log(f"stop at {self.at[:8]}")
                rec["stopped"] = True
                self.phase = "idle"
                self.wait(REPORT_WAIT_S, until=lambda: ep["episode"] in self.reports)
                if ep["episode"] not in self.reports:
                    self.warn(f"no report for {ep['episode']} within {REPORT_WAIT_S} s")
                return rec
            g = self.accept(kind)
            rec["goal_ids"].append(g["uuid"].hex())
            if kind == "move" and self.a.hold_first_goal and k == 0 and self.held_goal is None:
                self.held_goal = g["uuid"].hex()
                log(f"holding goal {self.held_goal} (to {target[:8]})")
                rec["held"] = self.held_goal
                self.phase = "driving"
                return rec
            if kind == "unreachable":
                rec["aborted"] += 1
                self.publish_odometry()
                self.finish(g, ABORTED)
                continue
            log(f"move to {target[:8]} ({math.dist(self.p, self.world.pos[target]):.2f} m)")
            if not self.move(g, target):
                log("move cancelled")
                if rec["path"][-1] != self.at:
                    rec["path"].append(self.at)
                continue
            rec["moves"] += 1
            rec["path"].append(target)
            self.moves_done += 1
            if self.a.quiet_after_first_move is not None and self.moves_done == 1:
                self.phase = "standing"
                log(f"quiet for {self.a.quiet_after_first_move} s")
                self.wait(self.a.quiet_after_first_move)
                rec["quiet_end"] = True
                return rec

    def hold_and_cancel(self, next_ep):
        """The held goal: 1 s later the next task; the edge must cancel the goal."""
        self.wait(HOLD_TASK_AFTER_S)
        self.publish_task(next_ep)
        held = bytes.fromhex(self.held_goal)
        ok = self.wait(CANCEL_WAIT_S, until=lambda: any(c["matched"] for c in self.cancels))
        if not ok:
            g = next((g for g in self.goals if g["uuid"] == held), None)
            raise Failure(
                f"no cancel of the held goal {self.held_goal} within {CANCEL_WAIT_S} s of the "
                f"next task (status still {g and g['status']}, cancels {self.cancels})"
            )

    def run(self):
        """Plays the episodes into self.records (kept when a Failure ends the run)."""
        out = self.records
        eps = self.world.episodes
        task_sent = False
        for k, ep in enumerate(eps):
            rec = self.episode(k, ep, task_sent)
            task_sent = False
            out.append(rec)
            if rec.get("quiet_end"):
                # The quiet test ends right away: its last status stays "standing".
                self.attach_reports()
                return
            if rec.get("held"):
                if k + 1 >= len(eps):
                    raise Failure("--hold-first-goal needs a next episode on the scan")
                self.hold_and_cancel(eps[k + 1])
                task_sent = True
        self.phase = "idle"
        # Reports can come after a cancelled episode's end: pick them up.
        self.wait(0.5)
        self.attach_reports()

    def attach_reports(self):
        for rec in self.records:
            rec["report"] = self.reports.get(rec["episode"])


def wait_for_edge(node, timeout):
    """The edge's node and its waypoints subscription on the liveliness graph."""
    fq, dds, h = node.keys_of("waypoints")
    want_sub = f"/MS/%/%/{EDGE_NODE}/{mangle(fq)}/{dds}/{h}/"
    end = time.time() + timeout
    seen = []
    while time.time() < end:
        seen = node.graph()
        node_up = any(k.endswith(f"/NN/%/%/{EDGE_NODE}") for k in seen)
        if node_up and any(want_sub in k for k in seen):
            return seen, True
        time.sleep(0.1)
    return seen, False


def main():
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--connect", required=True, help="zenoh endpoint, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--domain", type=int, default=0, help="ROS_DOMAIN_ID (0)")
    ap.add_argument("--data", default=os.environ.get("SFCO_DATA", "../shared/data"),
                    help="benchmark data (env SFCO_DATA)")
    ap.add_argument("--scan", default=None,
                    help="scan (default: that of R2R val-seen's first episode)")
    ap.add_argument("--episodes", type=int, default=5, help="R2R val-seen episodes of the scan (5)")
    ap.add_argument("--speed", type=float, default=2.0, help="driving speed, m/s (2.0)")
    ap.add_argument("--timeout", type=float, default=120.0, help="overall deadline, s (120)")
    ap.add_argument("--no-scene", action="store_true", help="publish no /sfco/scene captions")
    ap.add_argument("--hold-first-goal", action="store_true")
    ap.add_argument("--drive-s", type=float, default=None, metavar="S")
    ap.add_argument("--quiet-after-first-move", type=float, default=None, metavar="S2")
    ap.add_argument("--diagnostics", action="store_true")
    a = ap.parse_args()
    if a.speed <= 0 or a.episodes < 1:
        ap.error("--speed must be > 0 and --episodes >= 1")

    episodes = max(a.episodes, 2) if a.hold_first_goal else a.episodes
    world = World(a.data, a.scan, episodes)
    ts = typestore()
    node = Node(a.connect, a.domain, ts, a.diagnostics)
    robot = Robot(a, world, node, Msgs(ts))
    result = {"scan": world.scan, "episodes": robot.records, "cancels": robot.cancels,
              "diagnostics": robot.diagnostics, "tokens": [], "held_goal": None,
              "warnings": robot.warnings}
    code = 0
    try:
        seen, ok = wait_for_edge(node, a.timeout)
        result["tokens"] = seen
        if not ok:
            raise Failure(f"no {EDGE_NODE} node with a waypoints subscription on the graph")
        log(f"edge on the graph; scan {world.scan}, {len(world.episodes)} episodes")
        robot.run()
    except Failure as e:
        result["error"] = str(e)
        robot.attach_reports()
        code = 1
    finally:
        result["held_goal"] = robot.held_goal
        print(json.dumps(result))
        node.close()
    return code


if __name__ == "__main__":
    sys.exit(main())
