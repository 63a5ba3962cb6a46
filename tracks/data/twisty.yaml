# twisty: a small, narrow, winding loop: 36 wide everywhere on a 400 x 300 area.
#
# Smooth centre line with corners of every radius; there is little room to run wide, so a
# driver has to slow down for the tight ones.
format: 1
name: twisty
description: "Small narrow winding loop, 36 wide"
size: [400, 300]
centerline:
  points:
    - [170, 265]     # the finish line
    - [250, 265]
    - [310, 255]
    - [350, 220]
    - [355, 170]
    - [320, 140]
    - [270, 150]
    - [225, 178]
    - [182, 170]
    - [165, 135]
    - [190, 103]
    - [240, 94]
    - [295, 90]
    - [335, 85]
    - [356, 76]
    - [365, 55]
    - [356, 34]
    - [335, 25]
    - [280, 24]
    - [180, 35]
    - [110, 40]
    - [55, 60]
    - [35, 110]
    - [45, 180]
    - [70, 235]
    - [115, 262]
  width: 36
checkpoints: {count: 12}
start: {slots: 4}
randomize:                     # random starts: every car clear of the walls at the extremes
  x: [-2, 2]
  y: [-2, 2]
  heading: [-5, 5]
laps: 3
