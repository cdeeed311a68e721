# A copy of configs/hand/softhand.yaml with the distal phalanges' friction at 3.4 and every other
# link's and the palm's at 0.6 (issue 13, docs/twin.md, "Sixteenth pass"): on the 0.5 of mesh
# files, fingertips 1.7 and printed links 0.3 effective, the top of the published silicone-on-PLA
# range and the PLA-on-PLA one ([TV24], [SAN20]). Nothing else differs.
# The Pisa/IIT SoftHand (right hand) for the PyBullet twin: every number of the model is here.
#
# Sources (docs/twin.md compares the model with them, issue 13):
#  [PISA]  CentroEPiaggio/pisa-iit-soft-hand, soft_hand_description (urdf.xacro, inertia.xacro,
#          transmission.xacro): finger bases, half-joint layout, limits, synergy ratios.
#  [QB]    qbrobotics qbhand-ros, qb_hand_description (default.yaml, qbhand.utils.xacro): masses.
#  [PLUG]  NMMI SoftHand-Plugin: joint springs, tendon radii, motor torque.
#  [PAPER] Bonilla et al., "Grasping with Soft Hands": 19 joints, tau = R^T eta - K q, SR joints as
#          two revolute halves with a virtual link and a gear constraint, same closing profile.
#
# Palm frame P: origin at the centre of the palm's inner surface, +z out of the palm, +y from the
# wrist towards the middle finger, x = y cross z (so the thumb is on +x). The Pisa model's frame
# has fingers along its z and lateral along its y: here x = Pisa y + 0.0098 (fingers centred on
# the palm), y = Pisa z - 0.053 (palm centre), z = Pisa x - 0.0102: the finger bases 13.5 mm
# under the palm surface, so that the thumb's knuckle (9 mm above them in the Pisa model) stays
# inside the paper's 5 mm standoff when the palm faces a flat surface.
name: pisa-iit-softhand-right

palm:
  # [PISA] palmar face runs from Pisa z 2 mm to the finger bases at 104 mm (102 mm); the inner
  # surface is z = 0. (Before issue 13's fourth pass: 84.8 mm, 10 mm short of the middle finger.)
  box_size_m: [0.080, 0.102, 0.0365]
  box_center_m: [0.0, 0.0, -0.01825]
  # [QB] lists the palm at 0.450 kg, which with its finger masses makes 0.62 kg; the published
  # whole hand is about 0.48 kg, so the palm takes what the fingers leave: 0.48 - 0.1554 - 0.007.
  mass_kg: 0.3176

rolling_joint:
  virtual_link_m: 0.013        # [PISA] the second half-joint 13 mm after the first
  virtual_mass_kg: 0.0005      # small, not zero: PyBullet needs a mass on every link
  half_limits: {lower_rad: 0.0, upper_rad: 0.785}   # [PISA] each half 0..0.785 rad
  gear_max_force_Nm: 20.0      # strength of the gear constraint (well above any joint torque)
  gear_erp: 1.0                # the gear corrects the whole gap between the halves every step

# Finger frame: the finger points along +y, flexion (axis +x) curls it towards +z.
# Abduction axes are chosen so that a positive R adducts the finger towards the middle one:
# with [PISA]'s ratios (index -0.2, ring 0.2, little 0.4) the fingers close together.
fingers:
  - name: thumb
    base_xyz_m: [0.0394, 0.0023, -0.0050]   # [PISA] (0.0057, 0.0296, 0.0553), remapped
    base_rpy_rad: [0.0, -1.1442, -1.1868]   # [PISA] thumb frame (flexion axis twisted) in P
    abduction_axis: [0.4138, 0.0, -0.9104]  # [PISA] (0.375, -0.927, 0) in P: in the palm plane
    abduction_limits: {lower_rad: 0.0, upper_rad: 1.571}   # [PISA] thumb knuckle 0..1.571
    knuckle: {length_m: 0.020, radius_m: 0.0090, mass_kg: 0.0100}   # [QB] thumb knuckle 10 g
    phalanges:                              # [PISA] thumb phalanges short: 9 mm + 13 mm
      - {length_m: 0.009, radius_m: 0.0085, mass_kg: 0.0063}        # [QB] short 6.3 g
      - {length_m: 0.017, radius_m: 0.0085, mass_kg: 0.0090}        # [QB] distal 9 g, reach 25.5 mm
  - name: index
    base_xyz_m: [0.0293, 0.0407, -0.0135]   # [PISA] (-0.0033, 0.0195, 0.0937)
    base_rpy_rad: [0.0, 0.0, -0.0871]       # [PISA] pitch 85 deg: splayed 5 deg to the thumb side
    abduction_axis: [0.0, 0.0, -1.0]
    abduction_limits: {lower_rad: -0.524, upper_rad: 0.524}  # [PISA] +/-0.524
    knuckle: {length_m: 0.009, radius_m: 0.0085, mass_kg: 0.0095}   # [PISA] 9 mm; [QB] 9.5 g
    phalanges:
      - {length_m: 0.017, radius_m: 0.0085, mass_kg: 0.0082}        # medium: 17 + 13 mm; 8.2 g
      - {length_m: 0.009, radius_m: 0.0085, mass_kg: 0.0063}        # short: 9 + 13 mm; 6.3 g
      - {length_m: 0.017, radius_m: 0.0085, mass_kg: 0.0090}        # distal, reach 25.5 mm; 9 g
  - name: middle
    base_xyz_m: [0.0098, 0.0477, -0.0135]   # [PISA] (-0.0033, 0, 0.1007)
    base_rpy_rad: [0.0, 0.0, 0.0]
    abduction_axis: [0.0, 0.0, -1.0]
    abduction_limits: {lower_rad: -0.524, upper_rad: 0.524}
    knuckle: {length_m: 0.009, radius_m: 0.0085, mass_kg: 0.0095}
    phalanges:
      - {length_m: 0.017, radius_m: 0.0085, mass_kg: 0.0082}
      - {length_m: 0.009, radius_m: 0.0085, mass_kg: 0.0063}
      - {length_m: 0.017, radius_m: 0.0085, mass_kg: 0.0090}
  - name: ring
    base_xyz_m: [-0.0097, 0.0407, -0.0135]  # [PISA] (-0.0033, -0.0195, 0.0937)
    base_rpy_rad: [0.0, 0.0, 0.0520]        # [PISA] pitch 87 deg: splayed 3 deg to the little side
    abduction_axis: [0.0, 0.0, -1.0]
    abduction_limits: {lower_rad: -0.524, upper_rad: 0.524}
    knuckle: {length_m: 0.009, radius_m: 0.0085, mass_kg: 0.0095}
    phalanges:
      - {length_m: 0.017, radius_m: 0.0085, mass_kg: 0.0082}
      - {length_m: 0.009, radius_m: 0.0085, mass_kg: 0.0063}
      - {length_m: 0.017, radius_m: 0.0085, mass_kg: 0.0090}
  - name: little
    base_xyz_m: [-0.0292, 0.0307, -0.0135]  # [PISA] (-0.0033, -0.039, 0.0837)
    base_rpy_rad: [0.0, 0.0, 0.0871]        # [PISA] pitch 85 deg: splayed 5 deg outwards
    abduction_axis: [0.0, 0.0, -1.0]
    abduction_limits: {lower_rad: -0.524, upper_rad: 0.524}
    knuckle: {length_m: 0.009, radius_m: 0.0080, mass_kg: 0.0095}
    phalanges:                              # [PISA] the little finger uses short phalanges
      - {length_m: 0.009, radius_m: 0.0080, mass_kg: 0.0063}
      - {length_m: 0.009, radius_m: 0.0080, mass_kg: 0.0063}
      - {length_m: 0.0175, radius_m: 0.0080, mass_kg: 0.0090}   # reach 25.5 mm as the others

# Order: thumb_abd thumb_j1 thumb_j2, index_abd index_j1..j3, middle_*, ring_*, little_*.
synergy:
  # [PISA] thumb abduction 1.3, thumb flexion 1.3 (inner) and 1.0 (outer); abductions index -0.2,
  # middle 0, ring 0.2, little 0.4; every finger flexion 1.0.
  R: [1.3, 1.3, 1.0,
      -0.2, 1.0, 1.0, 1.0,
      0.0, 1.0, 1.0, 1.0,
      0.2, 1.0, 1.0, 1.0,
      0.4, 1.0, 1.0, 1.0]

# K per whole joint (N m/rad). [PLUG]: flexion 0.5, thumb 0.8 / 0.8 / 1.6. [PLUG]'s finger
# abduction 0.15 would drive every abduction into its limit at the closing torque with these
# ratios; 1.0 keeps the adduction at 8-16 deg, as the real hand shows.
stiffness_Nm_per_rad: [0.8, 0.8, 1.6,
                       1.0, 0.5, 0.5, 0.5,
                       1.0, 0.5, 0.5, 0.5,
                       1.0, 0.5, 0.5, 0.5,
                       1.0, 0.5, 0.5, 0.5]

joint_dynamics:
  # [PAPER] modelled the joints' Coulomb friction through damping; so does the twin.
  # [FACTS 2] a MuJoCo SoftHand-style model uses damping 0.04 and armature 0.001. The twin takes a
  # tenth of that armature (the reflected inertia of tendon and motor, about each joint axis; the
  # link masses stay real) and the matching damping, which holds the 6-9 g phalanges stable at a
  # 1 ms step and still closes the hand in about a second, as the real hand does.
  damping_Nms_per_rad: 0.02
  armature_kg_m2: 1.0e-4

motor:
  max_torque_Nm: 1.5           # [PLUG]
  pulley_radius_m: 0.0053      # [PLUG] tendon pulley on the motor
  joint_pulley_radius_m: 0.0033  # [PLUG] tendon radius at the finger joints
  closed_position_ticks: 19000   # facts 3: board ticks at full closure (per device in practice)

# The same closing command for every attempt [PAPER]: eta ramps up in 1.9 s and is held. The
# paper's 3 s first phase outlasts its free closure by about a second, so that closure takes
# about 2 s; with this ramp the twin's settles at 2.0 s (docs/twin.md; a 1 s ramp gave 1.16 s).
# eta is the synergy torque (tau = R^T eta); the motor gives eta * 0.0053/0.0033 N m for it.
closing_profile:
  time_s: [0.0, 1.9]
  eta_Nm: [0.0, 0.6]

contact:
  lateral_friction: 0.6          # printed links and palm (fourteenth pass)
  fingertip_lateral_friction: 3.4  # distal phalanges only (sixteenth pass, docs/twin.md)
  spinning_friction: 0.001
  rolling_friction: 0.0
  restitution: 0.0
