"""The synthetic log generator behind `voodoo simulate`.

`simulate_log(out_path, SimOptions(...)) -> SimSummary` renders a moving person (built-in `bow`,
`wave`, `walk`, or a BVH file) in a furnished room into an MCAP log as a robot would record it: ToF
depth, colour camera, laser scan, static transforms, and per depth frame the H-Anim joint positions
on `/voodoo/ground_truth`. See docs/simulate.md.
"""

from voodoo_cli.sim.options import SimEvent, SimOptions, SimSummary, parse_event, parse_resolution
from voodoo_cli.sim.simulate import simulate_log

__all__ = ["SimEvent", "SimOptions", "SimSummary", "parse_event", "parse_resolution", "simulate_log"]
