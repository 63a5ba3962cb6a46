# narrows: a 50-unit ring corridor with baffles that leave 35-unit gaps.
#
# Walls style with aim points, 500 x 400. On the top and bottom straights, baffles stand
# alternately from the outer wall and from the island, so the car must weave through gaps of
# 35 units (3.5 car widths); a baffle on the right straight narrows it to 35 too. Race direction is clockwise on screen.
format: 1
name: narrows
description: "Narrow ring corridor (50) with baffles leaving 35-unit gaps"
size: [500, 400]
walls:
  boundary: [[0, 0], [500, 0], [500, 400], [0, 400]]
  obstacles:
    - [[50, 50], [450, 50], [450, 350], [50, 350]]   # the island
    # top straight: from the outer wall, from the island, from the outer wall
    - [[145, 0], [155, 0], [155, 15], [145, 15]]
    - [[245, 35], [255, 35], [255, 50], [245, 50]]
    - [[345, 0], [355, 0], [355, 15], [345, 15]]
    # right straight: from the island
    - [[450, 195], [465, 195], [465, 205], [450, 205]]
    # bottom straight
    - [[345, 385], [355, 385], [355, 400], [345, 400]]
    - [[245, 350], [255, 350], [255, 365], [245, 365]]
    - [[145, 385], [155, 385], [155, 400], [145, 400]]
checkpoints:
  - [25, 25]
  - [200, 25]
  - [475, 25]
  - [475, 120]
  - [475, 375]
  - [300, 375]
  - [25, 375]
  - [25, 200]            # the finish
checkpoint_radius: 20
start:
  - [15, 232, 270]
  - [35, 248, 270]
  - [15, 264, 270]
  - [35, 280, 270]
randomize:
  x: [-3, 3]
  y: [-5, 5]
  heading: [-10, 10]
laps: 3
