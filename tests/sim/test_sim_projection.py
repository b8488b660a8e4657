"""The ground truth lies on the rendered person: joints projected with the log's own calibration and
static transforms land on the person in the depth and colour images, and the laser hits the shins."""

from __future__ import annotations

import numpy as np
import pytest
from sim_testlib import (
    color_image,
    depth_image_m,
    intrinsics_K,
    make_log,
    project,
    read_messages,
    stamp_ns,
    static_tf,
    truth_joints,
)

from voodoo_cli.sim.render import material_table, shade_rgb, static_view
from voodoo_cli.sim.rig import make_rig
from voodoo_cli.sim.scene import room_primitives

CASES = [
    {"motion": "wave"},
    {"motion": "bow", "duration_s": 3.0, "tof_rate_hz": 3.0, "camera_rate_hz": 3.0, "laser_rate_hz": 3.0},
    {"motion": "walk", "encoding": "foxglove", "height_m": 1.6, "girth_scale": 1.3},
    {"motion": "wave", "distance_m": 3.5, "yaw_deg": 30.0, "tof_resolution": (160, 124)},
]


def _truth_by_stamp(messages):
    return {m.decoded["timestamp_ns"]: m.decoded for m in messages["/voodoo/ground_truth"]}


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(f"{k}={v}" for k, v in c.items()))
def test_truth_joints_fall_on_the_person_in_the_depth_image(case):
    messages = read_messages(make_log(**case))
    tf = static_tf(messages)
    truth = _truth_by_stamp(messages)
    infos = messages["/tof/depth/camera_info"]
    checked = good = 0
    for depth_msg, info_msg in zip(messages["/tof/depth/image_raw"], infos):
        depth = depth_image_m(depth_msg.decoded)
        K = intrinsics_K(info_msg.decoded)
        _, joints = truth_joints(truth[stamp_ns(depth_msg.decoded)])
        uv, z = project(K, tf["tof_optical_frame"], joints)
        for (u, v), z_joint in zip(np.round(uv).astype(int), z):
            if not (2 <= u < depth.shape[1] - 2 and 2 <= v < depth.shape[0] - 2):
                continue  # e.g. the ankles, below the ToF's field of view
            window = depth[v - 2:v + 3, u - 2:u + 3]
            window = window[window > 0]
            if window.size == 0:
                continue
            checked += 1
            surface = np.median(window)
            # The surface lies in front of the joint centre: by a limb's half thickness, or by the whole
            # body for a far-side joint seen in profile (walk). The room behind is at 4.5 m or more.
            good += int(z_joint - 0.55 < surface < z_joint + 0.08)
    assert checked >= 10 * len(messages["/tof/depth/image_raw"]) // 2
    assert good / checked > 0.9


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(f"{k}={v}" for k, v in c.items()))
def test_truth_joints_fall_on_the_person_in_the_colour_image(case):
    messages = read_messages(make_log(**case))
    tf = static_tf(messages)
    truth = _truth_by_stamp(messages)
    truth_stamps = np.array(sorted(truth))
    # the empty room as the colour camera sees it (no person, no noise)
    rig = make_rig()
    room = room_primitives()
    view = static_view(room, rig.camera.origin_base, rig.camera.rays_base(), rig.camera)
    background = shade_rgb(view, material_table([p.material for p in room])[0])
    checked = good = 0
    for image_msg, info_msg in zip(messages["/camera/color/image_raw/compressed"],
                                   messages["/camera/color/camera_info"]):
        stamp = stamp_ns(image_msg.decoded)
        nearest = truth_stamps[np.argmin(np.abs(truth_stamps - stamp))]
        if abs(int(nearest) - stamp) > 20_000_000:
            continue  # only colour frames within 20 ms of a truth frame: the person moves
        rgb = color_image(image_msg.decoded).astype(float)
        K = intrinsics_K(info_msg.decoded)
        _, joints = truth_joints(truth[int(nearest)])
        uv, _ = project(K, tf["camera_color_optical_frame"], joints)
        for u, v in np.round(uv).astype(int):
            if not (1 <= u < 639 and 1 <= v < 479):
                continue
            checked += 1
            diff = np.abs(rgb[v - 1:v + 2, u - 1:u + 2] - background[v - 1:v + 2, u - 1:u + 2]).mean()
            good += int(diff > 25.0)
    if checked == 0:
        pytest.skip("no colour frame within 20 ms of a depth frame at these rates")
    assert good / checked > 0.9


@pytest.mark.parametrize("case", [{"motion": "wave"}, {"motion": "bow", "encoding": "foxglove"}],
                         ids=["wave", "bow-foxglove"])
def test_laser_hits_the_shins(case):
    messages = read_messages(make_log(**case))
    tf = static_tf(messages)
    laser2base = tf["laser_link"]
    base2laser = np.linalg.inv(laser2base)
    height = laser2base[2, 3]
    truth = _truth_by_stamp(messages)
    truth_stamps = np.array(sorted(truth))
    hits = 0
    for scan_msg in messages["/scan"]:
        scan = scan_msg.decoded
        ranges = np.asarray(scan.ranges, float)
        if hasattr(scan, "angle_min"):
            angles = scan.angle_min + np.arange(len(ranges)) * scan.angle_increment
        else:
            angles = np.linspace(scan.start_angle, scan.end_angle, len(ranges))
        stamp = stamp_ns(scan)
        joints = truth[int(truth_stamps[np.argmin(np.abs(truth_stamps - stamp))])]["joints"]
        for side in ("l", "r"):
            knee, ankle = np.array(joints[f"{side}_knee"]), np.array(joints[f"{side}_talocrural"])
            s = (knee[2] - height) / (knee[2] - ankle[2])
            shin = knee + s * (ankle - knee)
            p = base2laser[:3, :3] @ shin + base2laser[:3, 3]
            bearing, distance = np.arctan2(p[1], p[0]), np.hypot(p[0], p[1])
            near = np.abs(angles - bearing) <= np.radians(1.0)
            measured = ranges[near & np.isfinite(ranges)]
            assert measured.size, f"no laser return near the {side} shin"
            # the shin's surface: its axis minus a radius of 3-6 cm, plus the laser's 1 cm noise
            assert distance - 0.10 < measured.min() < distance - 0.01
            hits += 1
    assert hits == 2 * len(messages["/scan"])
