"""Training and evaluation of the reference models (imports torch and PyG).

:func:`train` runs the paper's protocol on swarmgen datasets; :func:`evaluate` reports
depth and segmentation metrics on the test split under the evaluation scenarios;
:func:`reproduce_table1` runs {gat, ca} x {12, 25, 50} and writes Table I.
"""

from .evaluate import evaluate
from .loop import train
from .metrics import Metrics
from .table import reproduce_table1

__all__ = ["Metrics", "evaluate", "reproduce_table1", "train"]
