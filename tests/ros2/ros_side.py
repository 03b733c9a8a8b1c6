"""The ROS 2 side of tests/ros2.rs: a real rclpy node (Fast DDS) that watches and commands merlin
as an RViz user would, and prints what it saw as one JSON object per line on stdout.

Phases (--phase):
  drive    /map, /odom, /scan, /amcl_pose, /particle_cloud, /tf's advertisement; /cmd_vel refused; malformed goals
           refused; the goal sent on /goal_pose, its acknowledgement timed; /plan.
  teleop   /initialpose moves the estimate; /cmd_vel drives (merlin-ros2 --allow-teleop); a yaw
           rate at standstill refused.
  bag      reads a converted ROS 2 MCAP with rosbags and deserialises every message.
ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST come from the test's environment.
"""

import argparse
import json
import math
import sys
import time


def say(**event):
    print(json.dumps(event), flush=True)


def yaw_quaternion(yaw):
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def bag(path, map_out):
    from rosbags.highlevel import AnyReader
    from pathlib import Path

    counts, first = {}, {}
    # every message's values, summed per topic (compared with the recording's own)
    sums = {"odom_x": 0.0, "odom_y": 0.0, "odom_v": 0.0, "amcl_x": 0.0, "amcl_var_x": 0.0, "scan_finite": 0.0,
            "plan_poses": 0, "update_cells": 0}
    tf = {}
    with AnyReader([Path(path)]) as reader:
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic not in first:
                first[conn.topic] = msg
            if conn.topic == "/odom":
                sums["odom_x"] += msg.pose.pose.position.x
                sums["odom_y"] += msg.pose.pose.position.y
                sums["odom_v"] += msg.twist.twist.linear.x
            elif conn.topic == "/amcl_pose":
                sums["amcl_x"] += msg.pose.pose.position.x
                sums["amcl_var_x"] += msg.pose.covariance[0]
            elif conn.topic == "/scan":
                sums["scan_finite"] += float(sum(r for r in msg.ranges if math.isfinite(r)))
            elif conn.topic == "/plan":
                sums["plan_poses"] += len(msg.poses)
            elif conn.topic == "/map_updates":
                sums["update_cells"] += len(msg.data)
            elif conn.topic == "/tf":
                for t in msg.transforms:
                    key = t.header.frame_id + ">" + t.child_frame_id
                    if key not in tf:
                        tf[key] = [t.transform.translation.x, t.transform.translation.y, t.transform.rotation.z,
                                   t.transform.rotation.w, t.header.stamp.sec * 10**9 + t.header.stamp.nanosec]
        types = {c.topic: c.msgtype for c in reader.connections}
    m = first.get("/map")
    if m is not None:
        with open(map_out, "wb") as f:
            f.write(m.data.astype("int8").tobytes())
    o = first.get("/odom")
    s = first.get("/scan")
    u = first.get("/map_updates")
    say(
        event="bag",
        counts=counts,
        sums=sums,
        tf=tf,
        types=types,
        map=None if m is None else {
            "width": m.info.width, "height": m.info.height, "resolution": float(m.info.resolution),
            "origin": [m.info.origin.position.x, m.info.origin.position.y],
            "stamp_ns": m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
        },
        odom=None if o is None else {
            "frame": o.header.frame_id, "child": o.child_frame_id,
            "x": o.pose.pose.position.x, "y": o.pose.pose.position.y,
            "stamp_ns": o.header.stamp.sec * 10**9 + o.header.stamp.nanosec,
        },
        scan=None if s is None else {"n": len(s.ranges), "frame": s.header.frame_id, "angle_min": float(s.angle_min)},
        map_update=None if u is None else {"x": u.x, "y": u.y, "width": u.width, "height": u.height, "cells": len(u.data),
                                           "occupied": int((u.data >= 65).sum())},
    )


def live(args):
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data
    from nav_msgs.msg import OccupancyGrid, Path, Odometry
    from sensor_msgs.msg import LaserScan
    from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped, Twist
    from diagnostic_msgs.msg import DiagnosticArray

    rclpy.init()
    node = Node("merlin_test_" + args.phase)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         history=HistoryPolicy.KEEP_LAST)
    seen = {"map": None, "odom": [], "scan": None, "amcl": [], "particles": None, "plan": None, "diag": []}

    def on_map(m):
        seen["map"] = m

    def on_odom(m):
        seen["odom"].append((time.monotonic(), m))

    def on_scan(m):
        seen["scan"] = m

    def on_amcl(m):
        seen["amcl"].append((time.monotonic(), m))

    def on_particles(m):
        seen["particles"] = m

    def on_plan(m):
        if m.poses:
            seen["plan"] = m

    def on_diag(m):
        for s in m.status:
            code = next((kv.value for kv in s.values if kv.key == "code"), None)
            seen["diag"].append((time.monotonic(), s.name, int(s.level[0]) if isinstance(s.level, bytes) else int(s.level),
                                 s.message, code))

    node.create_subscription(OccupancyGrid, "/map", on_map, latched)
    node.create_subscription(Odometry, "/odom", on_odom, 10)
    node.create_subscription(LaserScan, "/scan", on_scan, qos_profile_sensor_data)
    node.create_subscription(PoseWithCovarianceStamped, "/amcl_pose", on_amcl, latched)
    node.create_subscription(PoseArray, "/particle_cloud", on_particles, qos_profile_sensor_data)
    node.create_subscription(Path, "/plan", on_plan, 10)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 500)
    goal_pub = node.create_publisher(PoseStamped, "/goal_pose", 10)
    init_pub = node.create_publisher(PoseWithCovarianceStamped, "/initialpose", 10)
    cmd_pub = node.create_publisher(Twist, "/cmd_vel", 10)

    def spin_until(cond, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.02)
            if cond():
                return True
        say(event="timeout", waiting_for=what, diagnostics=[d[1:] for d in seen["diag"][-8:]])
        sys.exit(3)

    def spin_for(seconds, every=None, period=0.1):
        end = time.monotonic() + seconds
        nxt = time.monotonic()
        while time.monotonic() < end:
            if every is not None and time.monotonic() >= nxt:
                every()
                nxt += period
            rclpy.spin_once(node, timeout_sec=0.01)

    def diag_since(t0, name, needle=None, code=None):
        return [d for d in seen["diag"] if d[0] >= t0 and d[1] == name and (needle is None or needle in d[3])
                and (code is None or d[4] == str(code))]

    def goal_msg(x, y, yaw, frame="map"):
        g = PoseStamped()
        g.header.frame_id = frame
        g.header.stamp = node.get_clock().now().to_msg()
        g.pose.position.x, g.pose.position.y = x, y
        q = yaw_quaternion(yaw)
        g.pose.orientation.x, g.pose.orientation.y, g.pose.orientation.z, g.pose.orientation.w = q
        return g

    def odom_xy():
        o = seen["odom"][-1][1]
        return o.pose.pose.position.x, o.pose.pose.position.y

    def send_twist(v, w, seconds):
        t = Twist()
        t.linear.x, t.angular.z = v, w
        spin_for(seconds, every=lambda: cmd_pub.publish(t))

    # everything merlin publishes, heard
    spin_until(lambda: seen["map"] is not None and seen["odom"] and seen["scan"] is not None and seen["amcl"]
               and seen["particles"] is not None, 60, "map, odom, scan, amcl_pose and particle_cloud")
    m = seen["map"]
    with open(args.map_out, "wb") as f:
        f.write(bytes(bytearray((v + 256) % 256 for v in m.data)))
    say(event="map", width=m.info.width, height=m.info.height, resolution=m.info.resolution,
        origin=[m.info.origin.position.x, m.info.origin.position.y, m.info.origin.orientation.z, m.info.origin.orientation.w],
        frame=m.header.frame_id, stamp_ns=m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
    o = seen["odom"][-1][1]
    s = seen["scan"]
    a = seen["amcl"][-1][1]
    say(event="odom", frame=o.header.frame_id, child=o.child_frame_id, x=o.pose.pose.position.x, y=o.pose.pose.position.y)
    say(event="scan", frame=s.header.frame_id, n=len(s.ranges), angle_min=s.angle_min, angle_max=s.angle_max,
        range_max=s.range_max)
    say(event="amcl_pose", frame=a.header.frame_id, x=a.pose.pose.position.x, y=a.pose.pose.position.y,
        var_x=a.pose.covariance[0])
    p = seen["particles"]
    say(event="particle_cloud", frame=p.header.frame_id, n=len(p.poses),
        x=sum(q.position.x for q in p.poses) / max(len(p.poses), 1), y=sum(q.position.y for q in p.poses) / max(len(p.poses), 1),
        unit_quaternions=all(abs(q.orientation.z ** 2 + q.orientation.w ** 2 - 1.0) < 1e-6 for q in p.poses))
    say(event="topics", topics={n: t for n, t in node.get_topic_names_and_types()})
    # /diagnostics' publisher discovered (and matched a moment later) before anything is sent whose
    # answer comes there: statuses are volatile, and a quiet graph may send none for a while
    spin_until(lambda: node.count_publishers("/diagnostics") > 0, 30, "merlin-ros2's /diagnostics publisher")
    spin_for(0.5)
    # volatile topics: what is sent before merlin-ros2's subscription is matched is lost (as in ROS)
    for pub, name in [(goal_pub, "/goal_pose"), (init_pub, "/initialpose"), (cmd_pub, "/cmd_vel")]:
        spin_until(lambda: pub.get_subscription_count() > 0, 30, "merlin-ros2's subscription of " + name)

    if args.phase == "drive":
        # teleop is not allowed: every /cmd_vel refused aloud, the robot stays
        t0 = time.monotonic()
        x0, y0 = odom_xy()
        send_twist(0.3, 0.0, 1.0)
        spin_until(lambda: diag_since(t0, "merlin/ros2", "cmd_vel from ROS 2 refused"), 10, "cmd_vel refusal")
        spin_for(0.5)
        x1, y1 = odom_xy()
        say(event="cmd_vel_refused", moved=math.hypot(x1 - x0, y1 - y0),
            said=diag_since(t0, "merlin/ros2", "cmd_vel")[0][3])
        # malformed goals: each refused with a status naming the field, nothing planned
        gx, gy, gyaw = args.goal
        bad = {"nan": goal_msg(float("nan"), gy, gyaw), "frame": goal_msg(gx, gy, gyaw, frame="odom"),
               "outside": goal_msg(1000.0, gy, gyaw)}
        tilted = goal_msg(gx, gy, 0.0)
        tilted.pose.orientation.x, tilted.pose.orientation.w = 0.7071, 0.7071
        bad["tilted"] = tilted
        for name, g in bad.items():
            t0 = time.monotonic()
            goal_pub.publish(g)
            spin_until(lambda: diag_since(t0, "merlin/ros2", "goal from ROS 2 refused"), 10, "refusal of " + name)
            say(event="refused", case=name, said=diag_since(t0, "merlin/ros2", "goal from ROS 2 refused")[0][3])
        # the goal: accepted by merlin-ros2 and by the planner, timed from here
        t0 = time.monotonic()
        goal_pub.publish(goal_msg(gx, gy, gyaw))
        # Ros2Status::GoalAccepted
        spin_until(lambda: diag_since(t0, "merlin/ros2", code=10), 10, "merlin-ros2's acceptance")
        spin_until(lambda: diag_since(t0, "merlin/planning", code=args.planning_accepted_code), 10, "the planner's acceptance")
        ros2_ack = diag_since(t0, "merlin/ros2", code=10)[0][0] - t0
        planner_ack = diag_since(t0, "merlin/planning", code=args.planning_accepted_code)[0][0] - t0
        spin_until(lambda: seen["plan"] is not None, 60, "/plan")
        p = seen["plan"]
        last = p.poses[-1].pose.position
        say(event="goal", ros2_ack_s=ros2_ack, planner_ack_s=planner_ack, plan_frame=p.header.frame_id, plan_poses=len(p.poses),
            plan_end=[last.x, last.y])
        # drive until told to stop (the test ends this process when merlin run has exited)
        n0 = len(seen["odom"])
        spin_for(args.watch)
        speeds = [o.twist.twist.linear.x for _, o in seen["odom"][n0:]]
        say(event="watched", odom=len(seen["odom"]) - n0, max_speed=max(speeds, default=0.0))

    if args.phase == "teleop":
        # RViz's "2D Pose Estimate": the estimate jumps to it
        ax, ay = a.pose.pose.position.x, a.pose.pose.position.y
        ix, iy, iyaw = args.initial
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = "map"
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.pose.pose.position.x, msg.pose.pose.position.y = ix, iy
        q = yaw_quaternion(iyaw)
        msg.pose.pose.orientation.x, msg.pose.pose.orientation.y, msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = q
        cov = [0.0] * 36
        cov[0], cov[7], cov[35] = 0.05, 0.05, 0.02
        msg.pose.covariance = cov
        t0 = time.monotonic()
        init_pub.publish(msg)
        # Ros2Status::InitialPoseAccepted
        spin_until(lambda: diag_since(t0, "merlin/ros2", code=11), 10, "initial pose acceptance")
        t1 = diag_since(t0, "merlin/ros2", code=11)[0][0]
        # LocalisationStatus::InitialPose: the filter took it; the first estimate after that
        spin_until(lambda: diag_since(t0, "merlin/localisation", code=10), 10, "the localisation's taking it")
        t2 = diag_since(t0, "merlin/localisation", code=10)[0][0]
        spin_until(lambda: [e for e in seen["amcl"] if e[0] > t2], 10, "an estimate after the initial pose")
        e = [e for e in seen["amcl"] if e[0] > t2][0][1]
        say(event="initial_pose", before=[ax, ay], given=[ix, iy],
            after=[e.pose.pose.position.x, e.pose.pose.position.y],
            localisation_said=diag_since(t0, "merlin/localisation", code=10)[0][3])
        # /cmd_vel drives the car: forward, a gentle left
        x0, y0 = odom_xy()
        t0 = time.monotonic()
        send_twist(0.3, 0.2, 2.0)
        x1, y1 = odom_xy()
        speeds = [o.twist.twist.linear.x for t, o in seen["odom"] if t >= t0]
        yaw_rates = [o.twist.twist.angular.z for t, o in seen["odom"] if t >= t0 + 1.0]
        spin_for(1.0)
        x2, y2 = odom_xy()
        say(event="teleop", moved=math.hypot(x1 - x0, y1 - y0), max_speed=max(speeds, default=0.0),
            yaw_rate=sum(yaw_rates) / max(len(yaw_rates), 1), after_stop=math.hypot(x2 - x1, y2 - y1),
            speed_after=seen["odom"][-1][1].twist.twist.linear.x)
        # a car cannot turn on the spot
        t0 = time.monotonic()
        send_twist(0.0, 0.5, 0.3)
        spin_until(lambda: diag_since(t0, "merlin/ros2", "cmd_vel from ROS 2 refused"), 10, "refusal of a turn on the spot")
        say(event="spot_turn_refused", said=diag_since(t0, "merlin/ros2", "cmd_vel from ROS 2 refused")[0][3])

    node.destroy_node()
    rclpy.shutdown()


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--phase", choices=["drive", "teleop", "bag"], required=True)
    p.add_argument("--goal", type=lambda s: [float(v) for v in s.split(",")])
    p.add_argument("--initial", type=lambda s: [float(v) for v in s.split(",")])
    p.add_argument("--map-out")
    p.add_argument("--bag")
    p.add_argument("--watch", type=float, default=3.0)
    p.add_argument("--planning-accepted-code", type=int, default=11)
    args = p.parse_args()
    if args.phase == "bag":
        bag(args.bag, args.map_out)
    else:
        live(args)


if __name__ == "__main__":
    main()
