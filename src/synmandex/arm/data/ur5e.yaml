# Built-in UR5e, written by the synmandex developers from Universal Robots' published
# kinematic parameters ("DH parameters for calculations of kinematics and dynamics", UR
# support article; standard Denavit-Hartenberg convention, metres and radians) and the joint
# ranges of the UR5e data sheet (every joint +-360 deg; the elbow is limited to +-180 deg as in
# Universal Robots' ROS description, beyond which the arm folds into itself).
# Frames (docs/arm.md): base = DH frame 0 (z up along joint 1; the arm at q = 0 stretches along -x);
# body k = DH frame k-1 rotated by q_k about its z; flange = DH frame 6.
name: ur5e
dh:
  d: [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
  a: [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
  alpha: [1.5707963267948966, 0.0, 0.0, 1.5707963267948966, -1.5707963267948966, 0.0]
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]  # Universal Robots ROS names
lower: [-6.283185307179586, -6.283185307179586, -3.141592653589793, -6.283185307179586, -6.283185307179586, -6.283185307179586]
upper: [6.283185307179586, 6.283185307179586, 3.141592653589793, 6.283185307179586, 6.283185307179586, 6.283185307179586]
# Collision capsules in body frames (body 0 = base, bodies 1-6 move with joints 1-6), sized
# from the UR5e data sheet's link diameters (base 149 mm, shoulder/elbow housings about 150 mm,
# tubes about 120 mm (upper arm) and 110 mm (forearm), wrists 90 mm) and placed on the
# published offsets (shoulder offset 138 mm, elbow offset 131 mm along the joint-2 axis).
# a == b is a sphere.
capsules:
  - {body: 0, a: [0.0, 0.0, 0.0], b: [0.0, 0.0, 0.085], radius: 0.076}
  - {body: 1, a: [0.0, 0.0, 0.1625], b: [0.0, 0.0, 0.1625], radius: 0.095}
  - {body: 2, a: [0.0, 0.0, 0.138], b: [0.0, 0.0, 0.138], radius: 0.08}
  - {body: 2, a: [-0.05, 0.0, 0.138], b: [-0.375, 0.0, 0.138], radius: 0.063}
  - {body: 2, a: [-0.415, 0.0, 0.14], b: [-0.415, 0.0, 0.14], radius: 0.079}
  - {body: 3, a: [-0.01, 0.0, 0.03], b: [-0.01, 0.0, 0.03], radius: 0.073}
  - {body: 3, a: [-0.05, 0.0, 0.007], b: [-0.39, 0.0, 0.007], radius: 0.058}
  - {body: 4, a: [0.0, 0.0, 0.08], b: [0.0, 0.0, 0.135], radius: 0.048}
  - {body: 5, a: [0.0, 0.007, 0.07], b: [0.0, -0.021, 0.105], radius: 0.05}
  - {body: 6, a: [0.0, 0.0, 0.05], b: [0.0, 0.0, 0.065], radius: 0.043}
# Bodies whose capsules are checked against the table and the object (the base and shoulder
# stand on the table top).
table_check_bodies: [2, 3, 4, 5, 6]
# The XHand connector: the pose of the hand's root (wrist) link in the flange frame, a
# translation along the flange axis and a half turn; the fingers then point along +z of the
# flange. Derived from the UltraDexGrasp UR5e+XHand assembly (arm_hand_joint, base_joint).
connectors:
  xhand_right: {xyz: [0.0, 0.0, 0.023], rpy: [3.141592653589793, 0.0, 0.0]}
  xhand_left: {xyz: [0.0, 0.0, 0.023], rpy: [0.0, 3.141592653589793, 0.0]}
