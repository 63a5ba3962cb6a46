# grand-prix: a long circuit on the largest area, with a bit of everything.
#
# A long start-finish straight, a fast sweeper up the right side, a tight left-right into the
# infield, a hairpin at the top right, a fast top straight, a downhill S and a slow last
# complex before the straight. The width changes from 80 on the straights to 45 in the tight
# parts (one width per point).
format: 1
name: grand-prix
description: "Long varied circuit: straights, sweepers, a hairpin and an S, 45 to 80 wide"
size: [800, 600]
centerline:
  points:            # x, y; the width at each point is in `width` below, in the same order
    - [360, 540]     # the finish line, on the main straight
    - [480, 540]
    - [600, 538]
    - [680, 522]
    - [730, 470]
    - [738, 400]
    - [705, 345]
    - [640, 322]
    - [570, 312]
    - [525, 270]
    - [545, 215]
    - [610, 190]
    - [690, 165]
    - [735, 110]
    - [712, 58]
    - [645, 48]
    - [560, 60]
    - [480, 95]
    - [410, 140]
    - [340, 160]
    - [270, 150]
    - [215, 108]
    - [160, 68]
    - [95, 72]
    - [58, 130]
    - [65, 215]
    - [115, 275]
    - [185, 305]
    - [225, 360]
    - [200, 420]
    - [140, 450]
    - [100, 490]
    - [115, 534]
    - [200, 545]
    - [280, 542]
  width: [80, 80, 80, 75, 70, 65, 60, 55, 50, 45, 45, 50, 60, 60, 55, 55, 60, 70, 75, 75,
          70, 65, 60, 60, 60, 55, 50, 50, 45, 45, 50, 45, 50, 75, 80]
checkpoints: {count: 16}
start: {slots: 8}
randomize:
  x: [-5, 5]
  y: [-5, 5]
  heading: [-10, 10]
laps: 2
