# Is Varela's chemistry converged in dt at the shipped dt 1/60? The same model at four
# time steps, 64 seeds each, 300 s with the settled window [100, 300].
# Run from the repository root:  lqa sweep models/experiments/dt-convergence.yaml
# Table against dt 1/480:        python benchmarks/dt_convergence.py table runs/dt-convergence
model: models/varela.lqa
time: 300
seeds: 64
window: [100, 300]
grid:
  world.dt: [1/60, 1/120, 1/240, 1/480]
out: runs/dt-convergence
