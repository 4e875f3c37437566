# Every kind of key of an experiment file (docs/experiments.md).
model: models/varela.lqa
time: 200
every: 2                       # a row of counts.csv every 2 s
seeds: 3                       # seeds 1, 2, 3
window: [50, 200]
grid:                          # 2 values ...
  disintegration.rate: [0.0075, 0.02]
zip:                           # ... times 2 rows taken together: (10, 600) and (15, 700)
  world.brownian: [10, 15]
  place.S: [600, 700]
set:                           # the same for every point
  K.tether: 6
events:                        # added to every run
  - 'at 100: remove 3 L nearest K'
  - 'at 150 every 10: world.brownian += 0.5'
out: runs/complete-example
workers: 2
max_move: auto
