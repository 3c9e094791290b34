"""Seeing and trusting a dataset: pictures, inspection, verification and export.

One concept per module, each importing its heavy dependencies (matplotlib, OpenCV)
inside the functions that need them, so ``import swarmgen.tools`` stays light:

* :mod:`.views` -- the views of one frame (clean or a stored variant) read from a dataset
* :mod:`.palette` -- depth colour map and class colours (arrays in, RGB out)
* :mod:`.sheet` -- tiles placed pixel-exactly in a matplotlib figure, with labels
* :mod:`.preview` -- contact sheet of all drones at one frame (``swarmgen preview``)
* :mod:`.plots` -- trajectory, sensors, communication graph, overlap, corruptions (``swarmgen plot ...``)
* :mod:`.scene_preview` -- top-down map and oblique views of a scene (``swarmgen scene preview``)
* :mod:`.video` -- GIF / MP4 of one drone or the whole grid (``swarmgen video``)
* :mod:`.figures` -- input / ground truth / prediction sheet (``swarmgen eval --visualize``)
* :mod:`.inspect` -- summary table of a dataset (``swarmgen inspect``)
* :mod:`.verify` -- integrity check against the manifest (``swarmgen verify``)
* :mod:`.export` -- AirSim recording layout, plain PNG/NPY files, COCO, OpenCOOD (``swarmgen export``)

Pictures are written with matplotlib's Agg backend (never a display) and appear under
their final name only when complete.
"""
