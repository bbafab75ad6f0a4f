"""ChatStitch: surround-view human-machine co-perception.

The repository root is this package (see pyproject's package-dir): ``chatstitch.stitching``,
``chatstitch.rendering``, ``chatstitch.tools``, ``chatstitch.graph`` ...
"""

from chatstitch.errors import ChatStitchError, InputError, StitchingError

__all__ = ["ChatStitchError", "InputError", "StitchingError"]
__version__ = "0.1.0"
