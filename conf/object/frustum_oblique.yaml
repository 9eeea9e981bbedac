# An oblique frustum (issue 15.6's second experiment, scripts/lean_experiment.py --object frustum_oblique):
# a 50 × 52 mm rectangle scaled to top_scale = 0.5 at 120 mm about a local origin 37 mm outside its
# x = 37 face, so every section is the base halved towards that point.  The face at x = 37 leans
# outward by atan(37·0.5/120) = 8.8°, the one across it (x = 87) inward by atan(87·0.5/120) = 19.9°,
# the two y faces inward by atan(26·0.5/120) = 6.2° each.  Across x (50 mm) is the shorter grasp;
# across y (52 mm, 6.2° at both contacts) the one with the smaller lean: the lean term (grasp.lean)
# moves the choice from the first to the second.  The pitch that balances the x pair's contacts is
# (19.9 + 8.8)/2 = 14.4° (docs/physics.md): grasped above the centre of volume MuJoCo turns the object
# by more than the 10° success limit there.  0.091 kg at 500 kg/m³ (182 000 mm³); the centre of volume
# at 47 mm, 49.8 mm from the origin along x.
name: frustum_oblique
kind: frustum
vertices_mm: [[37.0, -26.0], [87.0, -26.0], [87.0, 26.0], [37.0, 26.0]]
top_scale: 0.5
height_mm: 120.0
pose: {x_mm: -52.0, y_mm: -4.0, yaw_deg: 20.0}
