# classic: the arena of Togelius & Lucas (2005), as this project reconstructs it.
#
# 400 x 300 units, outer wall on the border. A walled box from (100, 100) to (300, 200) with
# 5-unit walls has a 40-unit gap in its right wall (y 130 to 170): a car can drive into the box,
# a dead end. A wall protrudes from the top border at x 195 to 205, down to y 60.
# The five aim points run counter-clockwise on screen from the start; the last one, (50, 50),
# is the finish line. A lap along the corridors' middle is about 1000 units.
format: 1
name: classic
description: "The paper's arena: a walled box with a trap door and a wall from the top"
size: [400, 300]
walls:
  boundary: [[0, 0], [400, 0], [400, 300], [0, 300]]
  obstacles:
    # The box, drawn as one C-shaped wall that opens to the right through the gap.
    - [[100, 100], [300, 100], [300, 130], [295, 130], [295, 105], [105, 105],
       [105, 195], [295, 195], [295, 170], [300, 170], [300, 200], [100, 200]]
    # The wall that protrudes from the top border.
    - [[195, 0], [205, 0], [205, 60], [195, 60]]
checkpoints:          # aim points, reached within checkpoint_radius
  - [50, 250]
  - [200, 250]
  - [350, 150]
  - [200, 75]
  - [50, 50]
checkpoint_radius: 30
start:                # pole first: the paper's start, pointing straight down the screen
  - [50, 150, 90]
  - [75, 125, 90]
  - [50, 100, 90]
  - [75, 75, 90]
randomize:            # the paper's randomised starts
  x: [-10, 10]
  y: [-30, 30]
  heading: [-30, 30]
laps: 3
