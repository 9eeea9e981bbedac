"""What a user would otherwise do, kept small so the benchmark's ratios are honest.

* :mod:`.band` — perception on only the pixels the scan reads (a crop of the scan
  curve's bounding box), with the very stage functions the pipeline uses.
* :mod:`.carving` — the visual hull by 2-D occupancy-grid carving of the grasp plane
  and by 3-D voxel carving of the views' silhouettes, and the exact area IoU of a
  carved grid against a polygon.
* :mod:`.grasp_loop` — the grasp criterion J(φ) evaluated one angle at a time in plain
  Python (the same maths as :func:`softgrasp.stages.grasp_score.evaluate_lines`).

Nothing here is used by a run; ``python -m softgrasp bench`` times these against the stages.
"""
