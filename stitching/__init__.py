"""Stitching: rig model, baselines and (soon) SV-UDIS, all writing the same Panorama contract."""

from chatstitch.stitching.panorama import Panorama
from chatstitch.stitching.rig import Rig, load_images, load_rig, rig_from_folder
from chatstitch.stitching.stitcher import available_methods, stitch

__all__ = ["Panorama", "Rig", "available_methods", "load_images", "load_rig", "rig_from_folder", "stitch"]
