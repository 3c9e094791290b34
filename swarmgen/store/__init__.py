"""Dataset storage: HDF5 shards, the dataset manifest, atomic writes and locking.

Depends only on numpy, h5py (hdf5plugin lazily, for blosc) and ``swarmgen.config``.
"""

from .atomic import DatasetLockedError, DirLock, atomic_write, clean_stale_temps, write_text_atomic
from .manifest import (
    MANIFEST_NAME,
    DatasetConflictError,
    DatasetError,
    Manifest,
    config_hash,
    identity_difference,
    init_dataset,
    load_manifest,
    missing_shards,
    missing_variants,
    record_shard,
    record_variant,
    sha256_file,
    shard_frames,
    variant_key,
    verify_shards,
)
from .shard import (
    BODY_SCHEMA,
    COMPRESSIONS,
    EXTRA_SCHEMA,
    IMAGE_MODALITIES,
    REQUIRED_ATTRS,
    SENSOR_SCHEMA,
    ShardData,
    ShardError,
    ShardReader,
    read_shard,
    shard_name,
    write_shard,
)
from .spec import (
    POSE_TOL,
    SPEC,
    check_class_ids,
    check_dataset_spec,
    check_poses,
    check_shard_spec,
    dtype_text,
    pose_problems,
    shape_text,
    shard_dims,
    shard_spec_problems,
    spec_problem,
)
from .variant import VariantData, read_variant, variant_path, write_variant

__all__ = [
    "POSE_TOL", "SPEC", "check_class_ids", "check_dataset_spec", "check_poses", "check_shard_spec", "dtype_text",
    "pose_problems", "shape_text", "shard_dims", "shard_spec_problems", "spec_problem",
    "VariantData", "missing_variants", "read_variant", "record_variant", "variant_key", "variant_path",
    "write_variant",
    "BODY_SCHEMA", "COMPRESSIONS", "EXTRA_SCHEMA", "SENSOR_SCHEMA", "IMAGE_MODALITIES", "MANIFEST_NAME", "REQUIRED_ATTRS", "DatasetConflictError",
    "DatasetError", "identity_difference", "DatasetLockedError", "DirLock", "Manifest", "ShardData", "ShardError",
    "ShardReader", "atomic_write", "clean_stale_temps", "config_hash", "init_dataset",
    "load_manifest", "missing_shards", "read_shard", "record_shard", "sha256_file",
    "shard_frames", "shard_name", "verify_shards", "write_shard", "write_text_atomic",
]
