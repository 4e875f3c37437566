# The 16-run sweep of benchmarks/sweep_throughput.py: 4 points x 4 seeds x 60 s of Varela's model.
model: models/varela.lqa
time: 60
seeds: [1, 2, 3, 4]
grid:
  disintegration.rate: [0.0075, 0.02]
  world.brownian: [10, 15]
out: runs/throughput
