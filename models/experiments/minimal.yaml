# The minimal experiment file of docs/experiments.md, as written.
model: models/varela.lqa
time: 300
seeds: [1, 2, 3, 4]
window: [100, 300]
grid:
  disintegration.rate: [0.005, 0.01, 0.06]
  world.brownian: [10, 15]
out: runs/sweep-decay
