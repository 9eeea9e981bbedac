"""Segment stages: a view in, ``Segmentation(mask, score)`` out (config group ``segment``)."""

from softgrasp.stages.segment.base import Segmentation
from softgrasp.stages.segment.redness import RednessSegment

__all__ = ["Segmentation", "RednessSegment"]
