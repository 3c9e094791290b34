"""Plots of a dataset's flight, corruptions and conditions
(``swarmgen plot trajectory|graph|corruptions|conditions|overlap|sensors``)."""

from .conditions import plot_conditions
from .corruptions import plot_corruptions
from .graph import plot_graph
from .overlap import plot_overlap
from .sensors import plot_sensors
from .trajectory import plot_trajectory

PLOTS = {"trajectory": plot_trajectory, "graph": plot_graph, "corruptions": plot_corruptions}

__all__ = ["PLOTS", "plot_conditions", "plot_corruptions", "plot_graph", "plot_overlap", "plot_sensors", "plot_trajectory"]
