# The phase diagram of autopoiesis: how often the membrane holds the catalyst, over the
# disintegration rate (per second) and the Brownian strength delta. 6 x 4 points x 4 seeds x 300 s.
# Run from the repository root:  lqa sweep models/experiments/phase-diagram.yaml
model: models/varela.lqa
time: 300
seeds: [1, 2, 3, 4]
window: [100, 300]          # the summary averages over the settled part of each run
grid:
  disintegration.rate: [0.005, 0.0075, 0.01, 0.02, 0.04, 0.06]
  world.brownian: [10, 15, 20, 30]
out: runs/phase-diagram
