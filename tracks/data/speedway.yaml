# speedway: two 360-unit straights joined by half circles of radius 130, 100 wide.
#
# The fastest track of the library: a driver can hold top speed on the straights and carry
# it through the wide turns.
format: 1
name: speedway
description: "Long straights and wide half-circle turns, 100 wide"
size: [800, 400]
centerline:
  points:
    - [400, 330]
    - [500, 330]
    - [580, 330]
    - [645, 313]
    - [693, 265]
    - [710, 200]
    - [693, 135]
    - [645, 87]
    - [580, 70]
    - [500, 70]
    - [400, 70]
    - [300, 70]
    - [220, 70]
    - [155, 87]
    - [107, 135]
    - [90, 200]
    - [107, 265]
    - [155, 313]
    - [220, 330]
    - [300, 330]
  width: 100
checkpoints: {count: 10}
start: {slots: 8}
randomize:
  x: [-5, 5]
  y: [-5, 5]
  heading: [-10, 10]
laps: 3
