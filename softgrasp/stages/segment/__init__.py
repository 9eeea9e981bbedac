"""Segment stages: a view in, ``Segmentation(mask, score)`` out (config group ``segment``)."""

from softgrasp.stages.segment.base import Segmentation
from softgrasp.stages.segment.redness import RednessSegment
from softgrasp.stages.segment.background import BackgroundSegment
from softgrasp.stages.segment.color import ColorSegment

__all__ = ["Segmentation", "RednessSegment", "BackgroundSegment", "ColorSegment"]
