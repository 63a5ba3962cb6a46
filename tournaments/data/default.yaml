# The bundled default tournament: `racearena tournament` with no file runs this.
# Every field is documented in docs/tournaments.md; a tournament file gives only what it
# changes. The budget knobs (generations, population, trials, steps, laps, grids, bootstrap)
# are sized so that the whole tournament runs in under a minute on 2 cores (31 to 37 s of
# pipeline measured, on either backend); raise them for stronger drivers.
name: default
seed: 0
scoring: gates            # progress along the track

driver: {}                # sensor controller options (hidden, n_wall_sensors, ...): defaults

tracks:
  training: [classic, oval, chicane, speedway, esses, twisty]
  heldout: [oval-reverse, slalom]

generalist:
  scheme: incremental     # add the next training track when the best reaches `threshold`
  threshold: 1.5          # laps
  algorithm: cmaes
  population: 64
  generations: 120
  trials: 2
  steps: 400
  sigma0: 3.0
  finalists: 4
  selection_trials: 6

specialists:
  scratch: true           # from-scratch specialists as the control, same stage-2 budget
  algorithm: cmaes
  population: 32
  generations: 40
  trials: 2
  steps: 400
  sigma0: 1.0
  scratch_sigma0: 3.0
  finalists: 4
  selection_trials: 20

evaluation:
  trials: 20
  steps: 500

races:
  tracks: []              # empty: every training and held-out track
  laps: 2
  steps_per_lap: 600
  heat_size: 4
  grids: [qualifying, reversed]
  qualifying_steps: 600
  collisions: true
  baseline: true
  scratch: false
  drivers: []             # saved driver files that race too

standings:
  points: [25, 18, 15, 12, 10, 8, 6, 4, 2, 1]
  bootstrap: 200
  confidence: 0.95

report:
  replays: true
  replay_every: 2
  replay_scale: 0.8
  replay_fps: 30.0
