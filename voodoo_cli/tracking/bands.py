"""Elastic bands as artificial correspondences (paper 4.3).

Every band of a joint is added to both limbs: to one as model point -> data point (its own band point
-> the partner's), to the other the other way round, recomputed in every ICP step. A band's weight is
the joint's weight times a fixed multiple of the limb's measured weight, so the ratio between measured
and artificial correspondences is the same whatever the measurement count (paper: 0.4 < r < 0.7, see
`Joints.artificial_per_measured`). A band is one row with a weight, never repeated rows.

One exception, while tracking (`Joints.root_band_weight` "weaker"): the root's (the torso's) rows scale
with the smaller of its own and the partner's measured weight, so that a limb with little data does not
turn a torso that has plenty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voodoo_cli.model.body import BodyModel

__all__ = ["BandTable", "band_rows", "band_table"]


@dataclass(frozen=True)
class BandTable:
    """One row per (band, side): B rows for a body whose joints have B/2 bands.

    `limb` (B,) the limb the row acts on; `model_limb` (3, B) the band point in that limb's frame;
    `partner` (B,) the other limb; `partner_limb` (3, B) the band point in the partner's frame;
    `unit_weight` (B,) joint weight / number of bands of the joint; `on_root` (B,) the row acts on the
    body's root limb (the torso).
    """

    limb: np.ndarray
    model_limb: np.ndarray
    partner: np.ndarray
    partner_limb: np.ndarray
    unit_weight: np.ndarray
    on_root: np.ndarray


def band_table(body: BodyModel) -> BandTable:
    idx = body.limb_index()
    limb, partner, model, other, weight = [], [], [], [], []
    for j in body.joints:
        on_parent, on_child = j.band_points()
        n = len(on_parent)
        for own, oth, own_pts, oth_pts in (
            (j.parent_limb, j.child_limb, on_parent, on_child),
            (j.child_limb, j.parent_limb, on_child, on_parent),
        ):
            limb += [idx[own]] * n
            partner += [idx[oth]] * n
            model.append(own_pts)
            other.append(oth_pts)
            weight += [j.weight / n] * n
    if not limb:
        empty = np.zeros((3, 0))
        return BandTable(np.zeros(0, int), empty, np.zeros(0, int), empty, np.zeros(0), np.zeros(0, bool))
    roots = [idx[b.name] for b in body.limbs if b.parent is None]
    return BandTable(
        on_root=np.isin(np.asarray(limb, dtype=np.intp), roots),
        limb=np.asarray(limb, dtype=np.intp),
        model_limb=np.ascontiguousarray(np.concatenate(model).T),
        partner=np.asarray(partner, dtype=np.intp),
        partner_limb=np.ascontiguousarray(np.concatenate(other).T),
        unit_weight=np.asarray(weight, dtype=float),
    )


def band_rows(
    table: BandTable,
    limb2fixed: np.ndarray,
    measured_weight: np.ndarray,
    artificial_per_measured: float,
    min_limb_weight: float,
    target: str,
    goal_poses: np.ndarray | None = None,
    root_weight: str = "own",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Artificial correspondences for this step, in the acting limb's frame.

    `limb2fixed` (L, 4, 4) the current poses; `measured_weight` (L,) sum of measured weights per limb
    this step. `goal_poses` (L, 4, 4), default `limb2fixed`: where the band points are taken from — the
    ICP loop passes each limb's pose after a fit to its measurements alone, so a motion the whole body
    agrees on is not held back by bands pointing at the neighbours' old places.
    Returns model points (3, B), data points (3, B), weights (B,); the limb of row i is `table.limb[i]`.
    `target`: "partner" pulls each band point onto the partner's (paper), "midpoint" onto their middle.
    `root_weight`: "own" (paper: every row scales with its acting limb's measured weight) or "weaker": the
    root's rows scale with the smaller of the root's and the partner's measured weight.
    """
    R = limb2fixed[:, :3, :3]
    t = limb2fixed[:, :3, 3]
    G = limb2fixed if goal_poses is None else goal_poses
    Rg = G[:, :3, :3]
    tg = G[:, :3, 3]
    other_w = np.einsum("bij,jb->ib", Rg[table.partner], table.partner_limb) + tg[table.partner].T
    if target == "partner":
        goal = other_w
    else:
        goal = 0.5 * (np.einsum("bij,jb->ib", Rg[table.limb], table.model_limb) + tg[table.limb].T + other_w)
    data = np.einsum("bji,jb->ib", R[table.limb], goal - t[table.limb].T)
    acting = measured_weight[table.limb]
    if root_weight == "weaker":
        # a limb with little data (a hidden arm: its place is the posture rows' guess; a far arm with a few
        # stray points) pulls the torso as little as it is measured: the torso turned toward such limbs
        # in profile views (docs/tracker.md, "Hidden limbs")
        acting = np.where(table.on_root, np.minimum(acting, measured_weight[table.partner]), acting)
    base = np.maximum(acting, min_limb_weight)
    return table.model_limb, data, table.unit_weight * artificial_per_measured * base
