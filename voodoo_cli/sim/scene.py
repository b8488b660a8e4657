"""The static room the robot looks into: floor, walls, ceiling and furniture, in base_link.

The robot stands at the origin facing +x. The room gives the depth image a background at 3-6 m and
clutter (a shelf with books, a cabinet, a table whose legs the laser sees, a chair, a plant), and
the colour image two skin-coloured distractors far from the person: a poster of skin tone on the back
wall and a cardboard box on the floor. Clothing and room colours are chosen outside the usual
skin-colour range (YCrCb Cr 133..173, Cb 77..127), the distractors inside it.
"""

from __future__ import annotations

import numpy as np

from voodoo_cli.sim.primitives import Box, Ellipsoid, InsidePlane, Material, Primitive, TaperedCapsule

__all__ = ["ROOM_HALF_WIDTH_M", "SKIN_DISTRACTOR_NAMES", "room_primitives"]

ROOM_FRONT_M = 5.6  # back wall, in front of the robot (within the ToF's 7.5 m range)
ROOM_BACK_M = -1.5
ROOM_HALF_WIDTH_M = 4.0
ROOM_HEIGHT_M = 2.8

SKIN_DISTRACTOR_NAMES = ("poster", "cardboard_box")


def _box(name: str, lo, hi, rgb, nir: float = 0.6) -> Box:
    return Box(np.array(lo, float), np.array(hi, float), Material(tuple(c / 255 for c in rgb), nir), name)


def room_primitives() -> list[Primitive]:
    """All static shapes of the room (about 30), each with its material."""
    wall = Material((186 / 255, 192 / 255, 202 / 255), 0.7)
    prims: list[Primitive] = [
        InsidePlane(2, 0.0, +1.0, Material((105 / 255, 106 / 255, 112 / 255), 0.45), "floor"),
        InsidePlane(2, ROOM_HEIGHT_M, -1.0, Material((225 / 255, 226 / 255, 228 / 255), 0.8), "ceiling"),
        InsidePlane(0, ROOM_FRONT_M, -1.0, wall, "back_wall"),
        InsidePlane(0, ROOM_BACK_M, +1.0, wall, "rear_wall"),
        InsidePlane(1, ROOM_HALF_WIDTH_M, -1.0, Material((170 / 255, 186 / 255, 196 / 255), 0.7), "left_wall"),
        InsidePlane(1, -ROOM_HALF_WIDTH_M, +1.0, Material((176 / 255, 190 / 255, 182 / 255), 0.7), "right_wall"),
    ]
    F, W = ROOM_FRONT_M, ROOM_HALF_WIDTH_M
    prims += [
        # Skin-coloured distractors, far from the person: a poster (a face-sized print) and a box.
        _box("poster", (F - 0.02, -1.75, 1.15), (F, -1.05, 1.85), (222, 170, 138), 0.7),
        _box("cardboard_box", (4.0, -1.45, 0.0), (4.5, -0.95, 0.45), (200, 160, 118), 0.55),
        # A white shelf with coloured books on the back wall, left.
        _box("shelf", (F - 0.40, 1.15, 0.0), (F, 2.25, 1.95), (232, 232, 228), 0.8),
        _box("books_1", (F - 0.42, 1.22, 1.30), (F - 0.12, 1.55, 1.58), (40, 60, 150), 0.5),
        _box("books_2", (F - 0.42, 1.62, 1.30), (F - 0.12, 2.15, 1.55), (150, 30, 40), 0.5),
        _box("books_3", (F - 0.42, 1.22, 0.70), (F - 0.12, 1.90, 0.98), (30, 110, 60), 0.5),
        _box("door", (F - 0.03, -0.55, 0.0), (F, 0.40, 2.05), (120, 120, 135), 0.6),
        # A blue-grey cabinet on the right and a chair in front of it.
        _box("cabinet", (F - 0.55, -2.7, 0.0), (F, -1.9, 0.95), (70, 90, 120), 0.5),
        _box("chair_seat", (3.7, -2.45, 0.42), (4.15, -2.0, 0.47), (45, 45, 50), 0.3),
        _box("chair_back", (4.10, -2.45, 0.47), (4.15, -2.0, 0.95), (45, 45, 50), 0.3),
        _box("chair_leg_1", (3.72, -2.43, 0.0), (3.76, -2.39, 0.42), (80, 80, 85), 0.4),
        _box("chair_leg_2", (4.09, -2.43, 0.0), (4.13, -2.39, 0.42), (80, 80, 85), 0.4),
        _box("chair_leg_3", (3.72, -2.06, 0.0), (3.76, -2.02, 0.42), (80, 80, 85), 0.4),
        _box("chair_leg_4", (4.09, -2.06, 0.0), (4.13, -2.02, 0.42), (80, 80, 85), 0.4),
        # A table on the left between robot and back wall: its legs are leg-like laser returns.
        _box("table_top", (1.75, 1.55, 0.71), (2.55, 2.45, 0.75), (90, 96, 104), 0.5),
        _box("table_leg_1", (1.78, 1.58, 0.0), (1.83, 1.63, 0.71), (60, 60, 65), 0.4),
        _box("table_leg_2", (2.47, 1.58, 0.0), (2.52, 1.63, 0.71), (60, 60, 65), 0.4),
        _box("table_leg_3", (1.78, 2.37, 0.0), (1.83, 2.42, 0.71), (60, 60, 65), 0.4),
        _box("table_leg_4", (2.47, 2.37, 0.0), (2.52, 2.42, 0.71), (60, 60, 65), 0.4),
        _box("monitor", (2.05, 1.80, 0.75), (2.10, 2.30, 1.10), (25, 25, 30), 0.2),
        # A plant in the left far corner: pot and foliage.
        TaperedCapsule(np.array([F - 0.45, W - 0.45, 0.0]), np.array([F - 0.45, W - 0.45, 0.35]), 0.17, 0.19,
                       Material((140 / 255, 70 / 255, 60 / 255), 0.5), "plant_pot"),
        Ellipsoid(np.array([F - 0.45, W - 0.45, 0.85]), np.eye(3), np.array([0.35, 0.35, 0.5]),
                  Material((50 / 255, 110 / 255, 45 / 255), 0.7), "plant"),
        # A waste bin near the right wall, a low obstacle for the laser.
        TaperedCapsule(np.array([2.2, -W + 0.35, 0.0]), np.array([2.2, -W + 0.35, 0.40]), 0.14, 0.16,
                       Material((30 / 255, 30 / 255, 35 / 255), 0.3), "bin"),
    ]
    return prims
