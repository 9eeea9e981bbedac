# What a run records (softgrasp/viz/recording.py): run.rrd with every view's image and mask, and plots/*.png.
enabled: true   # write run.rrd
images: true    # log every view's image and mask (the largest part of run.rrd; needs the whole image)
plots: true     # write plots/*.png
