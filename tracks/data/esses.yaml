# esses: a loop of S-bends: a wave along the top and a snake down the right side.
#
# Centre-line style, 50 wide. The waves are gentle enough to flow through at speed with the
# right line, and punish a driver that turns late.
format: 1
name: esses
description: "S-bends: a wave along the top and a snake down the right side, 50 wide"
size: [600, 450]
centerline:
  points:
    - [70, 220]
    - [70, 170]
    - [82, 135]
    - [120, 116]
    - [170, 118]
    - [195, 110]
    - [220, 90]
    - [245, 70]
    - [270, 62]
    - [295, 70]
    - [320, 90]
    - [345, 110]
    - [370, 118]
    - [395, 110]
    - [420, 90]
    - [445, 70]
    - [470, 62]
    - [505, 72]
    - [525, 110]
    - [528, 150]
    - [520, 175]
    - [500, 200]
    - [480, 225]
    - [472, 250]
    - [480, 275]
    - [500, 300]
    - [520, 325]
    - [528, 350]
    - [518, 390]
    - [480, 410]
    - [420, 410]
    - [360, 410]
    - [300, 410]
    - [240, 410]
    - [180, 410]
    - [120, 410]
    - [85, 395]
    - [70, 350]
    - [70, 280]
  width: 50
checkpoints: {count: 14}
start: {slots: 8}
randomize:                     # random starts: every car clear of the walls at the extremes
  x: [-5, 5]
  y: [-5, 5]
  heading: [-10, 10]
laps: 3
