# Execute the grasp in MuJoCo (softgrasp/stages/execute/mujoco.py; the keys are MujocoHandConfig's fields,
# softgrasp/hardware/mujoco/hand.py): the true prism, a two-finger hand with soft round tips on an actuated wrist; above the centroid → open → descend → close → lift → hold.
# Units: mm, N, s, kg/m³, degrees. Values are the docs/physics.md prototype's unless said otherwise.
defaults:
  - mujoco_schema
friction: 1.0                   # μ_f tip–object; the face–face grasp needs μ_f ≥ tan α (0.414 at 22.5°, docs/physics.md)
tip_radius_mm: 9.0              # fingertip sphere radius (docs/physics.md prototype: 9 mm)
grip_force_n: 15.0              # closing force limit per finger (docs/physics.md prototype: 15 N)
solref_timeconst_s: 0.01        # tip softness: 0.01–0.02 holds at 15 N, 0.03 fails; ≥ 2 × timestep (docs/physics.md)
solref_dampratio: 1.0           # contact damping ratio, 1 = critically damped (MuJoCo default)
condim: 4                       # 4 = torsional friction of a soft contact, needed for the claim to show (docs/physics.md)
impratio: 10.0                  # ≥ 10 suppresses frictional creep; with impratio 1 and pyramidal cones the face–face grasp failed at every μ (docs/physics.md)
cone: elliptic                  # elliptic friction cones, needed with impratio for the claim to show (docs/physics.md)
noslip_iterations: 10           # noslip removes the residual torsional creep impratio leaves (docs/physics.md "or noslip")
timestep_s: 0.002               # integration step; the prototype timed 2 ms and 1 ms (docs/physics.md)
torsional_patch_radius_mm: 4.0  # contact patch radius of the gel tip: torsion = (3π/16)·μ_f·a (grasp_quality.py)
table_friction: 0.5             # object–table friction (wood on wood)
density_kg_m3: 500.0            # object density: the 67 mm triangle weighs 0.155 kg, weight/(2·grip) ≈ 0.05 (docs/physics.md)
open_margin_mm: 15.0            # each finger opens this far beyond its contact: aperture = d + 2·margin
clearance_mm: 30.0              # fingertips hover this far above the object's top before descending
lift_mm: 50.0                   # lift height after closing (issue 6: lift 50 mm)
hold_s: 1.0                     # hold time before success is judged (issue 6: hold 1 s)
max_aperture_mm: 150.0          # widest the hand opens (tip surface to tip surface); a wider grasp is an error
finger_length_mm: 120.0         # tip centre to palm underside; the palm must clear the object's top
max_slip_mm: 5.0                # success: slipped less than this relative to the fingers (issue 6)
max_rotation_deg: 10.0          # success: turned less than this relative to the fingers (issue 6)
record_trace: true              # log the simulation to run.rrd on the sim_time timeline (docs/formats.md)
reject_colliding: false         # true: a touch of the object or table before closing fails the grasp
