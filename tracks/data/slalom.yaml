# slalom: a rectangular loop with pillars standing in the top and bottom straights.
#
# Walls style with gates. The corridors are 120 to 140 wide, but the pillars (octagons of
# radius 10) sit alternately high and low every 60 units, so a fast line weaves between them.
# Race direction is clockwise on screen; the finish line crosses the left corridor.
format: 1
name: slalom
description: "Rectangular loop with pillars to weave through on both straights"
size: [600, 400]
walls:
  boundary: [[0, 0], [600, 0], [600, 400], [0, 400]]
  obstacles:
    - [[140, 120], [460, 120], [460, 280], [140, 280]]      # the island
    # pillars in the top straight (y 0 to 120)
    - [[240, 36], [237, 43], [230, 46], [223, 43], [220, 36], [223, 29], [230, 26], [237, 29]]
    - [[300, 84], [297, 91], [290, 94], [283, 91], [280, 84], [283, 77], [290, 74], [297, 77]]
    - [[360, 36], [357, 43], [350, 46], [343, 43], [340, 36], [343, 29], [350, 26], [357, 29]]
    - [[420, 84], [417, 91], [410, 94], [403, 91], [400, 84], [403, 77], [410, 74], [417, 77]]
    # pillars in the bottom straight (y 280 to 400)
    - [[420, 364], [417, 371], [410, 374], [403, 371], [400, 364], [403, 357], [410, 354],
       [417, 357]]
    - [[360, 316], [357, 323], [350, 326], [343, 323], [340, 316], [343, 309], [350, 306],
       [357, 309]]
    - [[300, 364], [297, 371], [290, 374], [283, 371], [280, 364], [283, 357], [290, 354],
       [297, 357]]
    - [[240, 316], [237, 323], [230, 326], [223, 323], [220, 316], [223, 309], [230, 306],
       [237, 309]]
checkpoints:          # gates, crossed in race order
  - [[180, 0], [180, 120]]
  - [[470, 0], [470, 120]]
  - [[460, 200], [600, 200]]
  - [[470, 280], [470, 400]]
  - [[180, 280], [180, 400]]
  - [[0, 200], [140, 200]]      # the finish line
start:                # heading up the left corridor, behind the finish line
  - [45, 212, 270]
  - [95, 228, 270]
  - [45, 244, 270]
  - [95, 260, 270]
  - [45, 276, 270]
  - [95, 292, 270]
randomize:
  x: [-10, 10]
  y: [-5, 5]
  heading: [-15, 15]
laps: 3
