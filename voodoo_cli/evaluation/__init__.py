"""Accuracy against ground truth (`voodoo eval`) and overlay pictures and videos (`voodoo render`)."""

from voodoo_cli.evaluation.metrics import EvalReport, JointStats, WorstFrame, evaluate, joint_group
from voodoo_cli.evaluation.truth import read_truth
from voodoo_cli.evaluation.writers import plot_errors, run_eval, write_errors_csv

__all__ = [
    "EvalReport",
    "JointStats",
    "WorstFrame",
    "evaluate",
    "joint_group",
    "plot_errors",
    "read_truth",
    "run_eval",
    "write_errors_csv",
]
