# A wider stereo DVS128 rig: 4 mm lenses (f = 100 px) with typical barrel distortion, a 15 cm
# baseline and a slight vergence. Values are representative, not a measured rig.
rig:
  name: dvs128-4mm
  cameras:
    left:
      model: DVS128
      resolution: [128, 128]
      intrinsics: [101.2, 100.6, 64.8, 62.1]
      distortion: [-0.28, 0.09, 0.0012, -0.0008, 0.0]
      timestamp_master: true
    right:
      model: DVS128
      resolution: [128, 128]
      intrinsics: [99.7, 99.9, 62.3, 65.4]
      distortion: [-0.26, 0.08, -0.0006, 0.0011, 0.0]
  extrinsics:
    R: [[0.9999500004166653, 0.0, -0.009999833334166664], [0.0, 1.0, 0.0], [0.009999833334166664, 0.0, 0.9999500004166653]]
    T: [-0.15, 0.002, 0.001]
  gravity_mps2: [0.0, 9.81, 0.0]
  safety_radius_m: 0.5
