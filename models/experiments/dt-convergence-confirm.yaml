# A second look at the two time steps that decide the default: dt 1/120 against 1/480, with
# seeds 65 to 128 added to the 64 of dt-convergence.yaml (copy its run folders into this 'out'
# first and the sweep resumes past them). 300 s, settled window [100, 300].
# Run from the repository root:  lqa sweep models/experiments/dt-convergence-confirm.yaml
model: models/varela.lqa
time: 300
seeds: 128
window: [100, 300]
grid:
  world.dt: [1/120, 1/480]
out: runs/dt-convergence-confirm
