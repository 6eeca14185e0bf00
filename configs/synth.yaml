# `vinetrain synth --config configs/synth.yaml`: the built-in synthetic vineyard (command-line options override).
sites: [grugliasco, baone]   # presets of the paper's two sites; any other name is a random site
frames: 40                   # per site and camera orientation
seed: 0
width: 640
height: 480
video: false
curve_radius: null           # metres; null = straight rows
side_yaw_deg: 23.5           # yaw of the left/right drives (corridor near x = 44 / 180 of 224, Table II)
lateral_amplitude: 0.08      # metres of lateral wander along a drive
heading_amplitude_deg: 2.0
bump_amplitude_deg: 1.0      # terrain pitch/roll of the camera
jpeg_quality: 92
