# chicane: an oval whose straights each hold an S-bend, 50 wide through the bends.
#
# After the finish line the bottom straight kinks left and right again; the top straight does
# the same. The track is 70 wide in the turns and narrows to 50 through the chicanes.
format: 1
name: chicane
description: "Oval with an S-bend chicane on each straight, 50 to 70 wide"
size: [600, 400]
centerline:
  points:            # with the width at each point
    - [230, 330]     # 60, the finish line
    - [290, 330]     # 50
    - [340, 308]     # 50
    - [380, 305]     # 50
    - [430, 325]     # 50
    - [480, 325]     # 60
    - [525, 280]     # 70
    - [535, 200]     # 70
    - [520, 115]     # 70
    - [470, 75]      # 60
    - [420, 75]      # 50
    - [370, 95]      # 50
    - [330, 95]      # 50
    - [280, 72]      # 50
    - [220, 70]      # 60
    - [150, 75]      # 70
    - [90, 115]      # 70
    - [72, 200]      # 70
    - [90, 285]      # 70
    - [150, 325]     # 70
  width: [60, 50, 50, 50, 50, 60, 70, 70, 70, 60, 50, 50, 50, 50, 60, 70, 70, 70, 70, 70]
checkpoints: {count: 12}
start: {slots: 8}
randomize:                     # random starts: every car clear of the walls at the extremes
  x: [-5, 5]
  y: [-5, 5]
  heading: [-10, 10]
laps: 3
