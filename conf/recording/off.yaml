# The sweep mode (issue 17): no run.rrd, no plots; result.json only. With nothing recording the whole
# image, the view stages read only the crop around the scan band and the simulator renders only that
# (softgrasp/stages/band.py): a run of n = 36 costs a fraction of a recorded one, with the same result.
enabled: false
images: false
plots: false
