"""swarmgen: synthetic multi-drone perception datasets.

Importing the package is cheap: no OpenGL, no torch.  Backends load lazily inside
the functions that need them.
"""

__version__ = "0.1.0"
FORMAT_VERSION = 1
