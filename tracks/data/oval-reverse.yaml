# oval-reverse: `oval` raced clockwise on screen (the points of `oval` in the opposite order,
# keeping point 0, the finish line, first).
format: 1
name: oval-reverse
description: "The oval, clockwise"
size: [600, 400]
centerline:
  points:
    - [300, 330]
    - [200, 330]
    - [130, 318]
    - [82, 270]
    - [70, 200]
    - [82, 130]
    - [130, 82]
    - [200, 70]
    - [300, 70]
    - [400, 70]
    - [470, 82]
    - [518, 130]
    - [530, 200]
    - [518, 270]
    - [470, 318]
    - [400, 330]
  width: 70
checkpoints: {count: 12}
start: {slots: 8}
randomize:                     # random starts: every car clear of the walls at the extremes
  x: [-10, 10]
  y: [-8, 8]
  heading: [-20, 20]
laps: 3
