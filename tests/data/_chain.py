"""The transform chains the data tests build: ``chain(threshold=..., dtype=...)`` is
``[DepthCap] [Resize] [Normalize, LongLabels] graph [CommModel [OverlapWeight]]
PoseFeatures``, written once so each test names only what it varies."""

from __future__ import annotations

from swarmgen.data import transforms as T


def chain(size=None, depth_cap=None, graph="radius", threshold=None, k=4, self_loops=False, dtype="float",
          mean=T.IMAGENET_MEAN, std=T.IMAGENET_STD, pose_scale=None, comm=None) -> T.Compose:
    threshold = 25.0 if threshold is None and graph != "overlap" else threshold
    steps = [T.DepthCap(depth_cap) if depth_cap is not None else None, T.Resize(size) if size is not None else None]
    if dtype == "float":
        steps += [T.Normalize(mean, std), T.LongLabels()]
    steps.append({"radius": lambda: T.RadiusGraph(threshold, self_loops), "knn": lambda: T.KNNGraph(k, self_loops),
                  "complete": lambda: T.CompleteGraph(self_loops),
                  "overlap": lambda: T.OverlapGraph(threshold, self_loops)}[graph]())
    if comm is not None:
        steps.append(comm)
        if graph == "overlap":
            steps.append(T.OverlapWeight())
    steps.append(T.PoseFeatures(pose_scale))
    return T.Compose(steps)
