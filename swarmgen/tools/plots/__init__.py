"""Plots of a dataset's flight and corruptions (``swarmgen plot trajectory|graph|corruptions``)."""

from .corruptions import plot_corruptions
from .graph import plot_graph
from .trajectory import plot_trajectory

PLOTS = {"trajectory": plot_trajectory, "graph": plot_graph, "corruptions": plot_corruptions}

__all__ = ["PLOTS", "plot_corruptions", "plot_graph", "plot_trajectory"]
