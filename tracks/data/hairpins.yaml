# hairpins: a serpentine of three 180-degree hairpins and a long straight back.
#
# Walls style with gates, 800 x 600. Fingers of wall stand alternately from the top border and
# from the wall that divides the serpentine from the bottom straight; each hairpin turns round a
# finger's tip through a 100-unit gap. The top-right corner is solid (part of the boundary).
format: 1
name: hairpins
description: "Three hairpins round the tips of wall fingers, then a long straight back"
size: [800, 600]
walls:
  boundary: [[0, 0], [605, 0], [605, 380], [800, 380], [800, 600], [0, 600]]
  obstacles:
    # the dividing wall with two fingers standing on it
    - [[100, 480], [145, 480], [145, 100], [155, 100], [155, 480], [445, 480], [445, 100],
       [455, 100], [455, 480], [700, 480], [700, 500], [100, 500]]
    # the finger hanging from the top border
    - [[295, 0], [305, 0], [305, 380], [295, 380]]
checkpoints:
  - [[0, 300], [145, 300]]       # up the first channel
  - [[150, 0], [150, 100]]       # hairpin 1, over a finger
  - [[155, 240], [295, 240]]
  - [[300, 380], [300, 480]]     # hairpin 2, under a finger
  - [[305, 200], [445, 200]]
  - [[450, 0], [450, 100]]       # hairpin 3
  - [[455, 240], [605, 240]]
  - [[700, 490], [800, 490]]     # down into the straight
  - [[400, 500], [400, 600]]     # the finish line
start:                # on the straight, heading left
  - [412, 530, 180]
  - [428, 570, 180]
  - [444, 530, 180]
  - [460, 570, 180]
  - [476, 530, 180]
  - [492, 570, 180]
randomize:
  x: [-5, 5]
  y: [-10, 10]
  heading: [-15, 15]
laps: 2
