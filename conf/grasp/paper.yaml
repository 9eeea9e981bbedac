# The paper's criterion J = k1*d + k2*alpha over lines through the hull's centroid (softgrasp/stages/grasp_score.py).
defaults:
  - paper_schema
k1: ${k1}                # the top-level k1 / k2 (python -m softgrasp run k2=0.001)
k2: ${k2}
normalize: true          # d divided by the radius of the hull's smallest enclosing circle
grid: 3600               # line directions over [0, 180) besides the exact vertex directions
vertex_capture_mm: 0.0   # a contact this close to a real vertex holds the vertex
lean: true               # views at several heights (capture.heights_mm): alpha also counts the faces' lean
