# The SIR epidemic of models/sir.lqa against its infection rate, on a log-spaced grid (each value
# twice the last): below about 0.2 per second the first cases recover before they pass it on; above
# it the epidemic peaks sooner and higher and leaves fewer agents untouched.
# lqa sweep models/experiments/sir-sweep.yaml && lqa stats runs/sir-sweep && lqa plot runs/sir-sweep
model: models/sir.lqa
time: 120
seeds: 4
grid:
  infection.rate: [0.1, 0.2, 0.4, 0.8, 1.6]
summary: [peak(I), peak_time(I), final(R), time_to(I >= 50)]
out: runs/sir-sweep
