"""The girth from the outline (`calibrate_fit.silhouette_width_ratio`) on synthetic depth views of a thigh.

The person's thigh is 25 % thicker than the model it was tracked with; the points are what a depth camera
at the fixed frame's origin sees of it: pixel columns evenly spaced across the limb (at a random phase),
the front of the surface only, with centimetres of range noise along the line of sight, and half of the
mixed pixels on the outlines dropped.
"""

from __future__ import annotations

import numpy as np
import pytest

from voodoo_cli.model import load_body_model
from voodoo_cli.model.transforms import make_transform, rotation_about
from voodoo_cli.tracking.calibrate_fit import FitFrame, silhouette_width_ratio

GROUP = ("l_upper_leg", "r_upper_leg")


def _front_points(T: np.ndarray, params: np.ndarray, pitch_m: float, noise_m: float,
                  rng: np.random.Generator) -> np.ndarray:
    """(N, 3) fixed-frame points on the camera-facing side of the limb (pose T (4, 4), sizes (5,))."""
    a0, b0, a1, b1, length = params
    centre = T[:3, :3] @ np.array([0.0, 0.0, 0.5 * length]) + T[:3, 3]
    sight = T[:3, :3].T @ centre  # line of sight in the limb frame
    d = np.array([sight[0], sight[1]]) / np.hypot(sight[0], sight[1])
    c = np.array([-d[1], d[0]])
    out = []
    for z in np.arange(rng.uniform(0, pitch_m), length, pitch_m):
        s = z / length
        a, b = a0 + (a1 - a0) * s, b0 + (b1 - b0) * s
        half = np.sqrt((a * c[0]) ** 2 + (b * c[1]) ** 2)  # outline half-width across the line of sight
        columns = np.arange(-half + rng.uniform(0, pitch_m), half, pitch_m)
        # the pixel straddling each outline is a mixed pixel, and the flying-pixel filter drops it (a ToF,
        # and the simulator, mix about every other one: half a column lost per side)
        columns = columns[(columns > columns[0]) | (rng.random(columns.size) < 0.5)]
        columns = columns[(columns < columns[-1]) | (rng.random(columns.size) < 0.5)]
        for u in columns:
            # the front point at offset u: on the ellipse, the side facing the camera (against d)
            t = np.linspace(0, 2 * np.pi, 721)
            ring = np.stack([a * np.cos(t), b * np.sin(t)])
            front = ring[:, (ring.T @ d) < 0]
            k = int(np.argmin(np.abs(front.T @ c - u)))
            q = np.array([front[0, k], front[1, k], z])
            q[:2] += d * rng.normal(0.0, noise_m)  # range noise along the line of sight
            out.append(T[:3, :3] @ q + T[:3, 3])
    return np.array(out)


def _frames(thicker: float, pitch_m: float, noise_m: float, seed: int,
            yaw_rad: float = 0.0) -> tuple[list[FitFrame], list[tuple[np.ndarray, np.ndarray]]]:
    """Four views of the thighs (turned -0.6 .. 0.6 rad, 2.8 m away) and each point's limb (the assignment)."""
    model = load_body_model()
    rng = np.random.default_rng(seed)
    frames, assigned = [], []
    for k in range(4):
        body2fixed = make_transform(rotation_about([0, 0, 1], yaw_rad + 0.4 * k - 0.6), [2.8, 0.2 * k - 0.3, 0.0])
        rest = model.rest_limb2body()
        poses = np.stack([body2fixed @ rest[n] for n in model.limb_names])
        pts, limbs = [], []
        for name in GROUP:
            i = model.limb_names.index(name)
            true_params = model.limb(name).params.copy()
            true_params[:4] *= thicker
            p = _front_points(poses[i], true_params, pitch_m, noise_m, rng)
            pts.append(p)
            limbs.append(np.full(len(p), i))
        pts = np.concatenate(pts)
        frames.append(FitFrame(k, poses, model, pts, np.ones(len(pts)), np.array([0.0, 0.0, 1.0]), None))
        assigned.append((np.arange(len(pts)), np.concatenate(limbs)))
    return frames, assigned


@pytest.mark.parametrize("pitch_m", [0.012, 0.02])  # a ToF pixel at about 2.8 m and at 4 m
@pytest.mark.parametrize("thicker", [0.75, 1.0, 1.25])
def test_the_outline_gives_the_girth_whatever_the_range_noise(thicker, pitch_m):
    frames, assigned = _frames(thicker, pitch_m, noise_m=0.02, seed=int(100 * thicker + 1000 * pitch_m))
    width = silhouette_width_ratio(GROUP, frames, assigned)
    assert width is not None and width.instances == 8
    assert width.ratio == pytest.approx(thicker, rel=0.1)  # five columns at 4 m: a fifth of a width each


def test_a_limb_seen_end_on_has_no_outline():
    model = load_body_model()
    frames, assigned = _frames(1.25, 0.012, 0.005, seed=7)
    f = frames[0]
    poses = f.limb2fixed.copy()
    for name in GROUP:  # both thighs pointing straight away from the camera
        i = model.limb_names.index(name)
        poses[i] = make_transform(rotation_about([0, 1, 0], np.pi / 2), poses[i][:3, 3])
    end_on = FitFrame(0, poses, model, f.points_xyz, f.weights, f.up, None)
    assert silhouette_width_ratio(GROUP, [end_on], assigned[:1]) is None


def test_too_few_points_give_no_ratio():
    frames, assigned = _frames(1.0, 0.012, 0.005, seed=8)
    f = frames[0]
    few = FitFrame(0, f.limb2fixed, f.body, f.points_xyz[:10], f.weights[:10], f.up, None)
    assert silhouette_width_ratio(GROUP, [few], [(assigned[0][0][:10], assigned[0][1][:10])]) is None
