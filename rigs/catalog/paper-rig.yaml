# The stereo rig of Mueggler et al. (ECMR 2015): two DVS128 side by side, 12 cm apart.
# f = 129 px gives 3.1 px of disparity at 5 m, as the paper states; the paper gives no
# distortion, so none is assumed. Left is the timestamp master (wire its OUT to the right's IN).
rig:
  name: paper
  cameras:
    left:
      model: DVS128
      resolution: [128, 128]
      intrinsics: [129.0, 129.0, 63.5, 63.5]
      distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
      timestamp_master: true
    right:
      model: DVS128
      resolution: [128, 128]
      intrinsics: [129.0, 129.0, 63.5, 63.5]
      distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  # OpenCV convention: X_right = R X_left + T (the right camera sits 12 cm to the left camera's +x).
  extrinsics:
    R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    T: [-0.12, 0.0, 0.0]
  # Gravity in the left camera frame: camera level, y down, as the paper assumes.
  gravity_mps2: [0.0, 9.81, 0.0]
  safety_radius_m: 0.5
