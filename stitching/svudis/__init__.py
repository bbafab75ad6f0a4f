"""SV-UDIS: the paper's unsupervised deep stitching network for the non-global-overlapping case.

One stage per module: ``backbone`` (masked features at 1/8 and 1/16), ``correlation`` (the
contextual correlation layer), ``network`` (homography and mesh heads), ``losses`` (alignment,
distortion and the rectangular constraints), ``data`` and ``train`` (``chatstitch train``),
``checkpoint`` (save / load with clear errors) and ``estimate`` (the pairwise motions the stitcher
uses, propagated to the centre camera).
"""
