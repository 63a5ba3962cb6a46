# classic-reverse: the paper's arena raced the other way round (clockwise on screen).
#
# Same walls as `classic`; the aim points are listed in the opposite order and the grid faces
# up the screen. The finish line is now the aim point below the start, (50, 250).
format: 1
name: classic-reverse
description: "The paper's arena, clockwise"
size: [400, 300]
walls:
  boundary: [[0, 0], [400, 0], [400, 300], [0, 300]]
  obstacles:
    - [[100, 100], [300, 100], [300, 130], [295, 130], [295, 105], [105, 105],
       [105, 195], [295, 195], [295, 170], [300, 170], [300, 200], [100, 200]]
    - [[195, 0], [205, 0], [205, 60], [195, 60]]
checkpoints:
  - [50, 50]
  - [200, 75]
  - [350, 150]
  - [200, 250]
  - [50, 250]
checkpoint_radius: 30
start:                # pointing straight up the screen
  - [50, 150, 270]
  - [75, 175, 270]
  - [50, 200, 270]
  - [75, 225, 270]
randomize:
  x: [-10, 10]
  y: [-30, 30]
  heading: [-30, 30]
laps: 3
