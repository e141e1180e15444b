# Published joint-space mode vectors at the stepping pose (docs/method.md section 5), rows in the
# canonical joint order [FR, FL, HR, HL] x [shoulder, hip, knee]; scale arbitrary. Kept to
# cross-check the modal analysis (the symmetry pattern between legs must agree) and as the
# default w of a robot without computed modes.
source: published
description: published (docs/method.md section 5), joint-space vectors at the stepping posture
postures:
  stepping:
    modes:
      1: {w: [0.75, 1.31, -1.10, -0.75, -1.31, 1.10, 1.14, 0.82, -0.64, -1.14, -0.82, 0.64]}
      2: {w: [-0.07, 4.30, 1.31, -0.07, 4.30, 1.31, -0.02, 1.36, 4.07, -0.02, 1.36, 4.07]}
      3: {w: [0.97, -0.34, -0.65, -0.97, 0.34, 0.65, -0.79, -0.25, -0.46, 0.79, 0.25, 0.46]}
      4: {w: [-0.38, 7.22, -8.74, -0.40, 7.23, -8.74, 0.13, 5.30, -6.60, 0.12, 5.31, -6.60]}
      5: {w: [-0.08, 0.58, -2.47, -0.07, 0.57, -2.46, -0.06, -3.26, 1.27, -0.05, -3.27, 1.28]}
      6: {w: [-1.08, 0.95, -0.94, 1.08, -0.95, 0.95, -1.00, 1.12, -1.08, 1.00, -1.11, 1.07]}
