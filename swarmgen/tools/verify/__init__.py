"""Integrity check of a dataset against its manifest (``swarmgen verify``).

Every shard and variant file the manifest names is checked by a list of named checks
(:data:`~.run.SHARD_CHECKS`, :data:`~.run.VARIANT_CHECKS`, the frame checks
:data:`~.pixels.FRAME_CHECKS`), in this order: present, size and sha256 as recorded
(truncated / altered); a readable HDF5 file of this dataset and format version with
its required attributes (foreign: another dataset's or shard's file, a file of a newer
swarmgen); every dataset's dtype (byte order included) and shape against the format
(swarmgen/store/spec.py), the truths the dataset was rendered with included; then its
contents, read view by view: no NaN or infinite values, depth >= 0, class ids in the
class table, instance ids in the instance table, depth == 0 exactly where instance ==
0, the optional truths' invariants, rigid camera poses and unit quaternions that agree
with them, the shard's global frame numbers; the vehicle table (swarmgen/tools/verify/
vehicles.py) and a physical flight's records (physical.py).  A check whose failure
makes the later ones meaningless (a gate) stops that file's checks.

Each problem is one line, ``PATH: what is wrong; how to fix it [check: NAME]``, that
names frames by their global index in the dataset.
"""

from .context import CORRUPT_FIX, RENDER_FIX
from .pixels import FRAME_CHECKS
from .report import Check, Problem, Report
from .run import SHARD_CHECKS, VARIANT_CHECKS, check_shard, check_variant, verify_dataset

__all__ = ["CORRUPT_FIX", "Check", "FRAME_CHECKS", "Problem", "RENDER_FIX", "Report", "SHARD_CHECKS",
           "VARIANT_CHECKS", "check_shard", "check_variant", "verify_dataset"]
