# oval: two straights joined by two half circles, counter-clockwise on screen.
#
# Centre-line style: the file gives only the line and a width; the 12 gates and the 8-car grid
# are generated (gates evenly along the line, the last at point 0, the finish line; the grid
# stands behind it). `oval-reverse` is the same track the other way round.
format: 1
name: oval
description: "Two straights and two half circles, 70 wide; an easy first track"
size: [600, 400]
centerline:
  points:                      # listed in race direction; point 0 is the finish line
    - [300, 330]
    - [400, 330]
    - [470, 318]
    - [518, 270]
    - [530, 200]
    - [518, 130]
    - [470, 82]
    - [400, 70]
    - [300, 70]
    - [200, 70]
    - [130, 82]
    - [82, 130]
    - [70, 200]
    - [82, 270]
    - [130, 318]
    - [200, 330]
  width: 70
checkpoints: {count: 12}
start: {slots: 8}
randomize:                     # random starts: every car clear of the walls at the extremes
  x: [-10, 10]
  y: [-8, 8]
  heading: [-20, 20]
laps: 3
