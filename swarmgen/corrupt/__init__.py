"""Image corruptions (registry, seeding rule); arrays in, arrays out, no files here.

    from swarmgen.corrupt import corrupt_view, names
    noisy, params = corrupt_view(rgb, "mb+sn", 3, seed, frame, drone)
"""

from .registry import (
    REGISTRY,
    SEVERITIES,
    Corruption,
    apply,
    check_severity,
    corrupt_view,
    get,
    names,
    register,
    view_rng,
)

__all__ = ["REGISTRY", "SEVERITIES", "Corruption", "apply", "check_severity", "corrupt_view", "get",
           "names", "register", "view_rng"]
