# Is it the physics or the chemistry's timing that makes Varela's closure depend on dt?
# dt 1/60 with 'substeps 2' steps the physics (contacts, springs, kicks) at 1/120 but looks
# for reactions once per 1/60. Compare with dt 1/60 and dt 1/120 of dt-convergence.yaml
# (the same 64 seeds): python benchmarks/dt_convergence.py table runs/dt-substeps
# Run from the repository root:  lqa sweep models/experiments/dt-substeps.yaml
model: models/varela.lqa
time: 300
seeds: 64
window: [100, 300]
set:
  world.dt: 1/60
grid:
  world.substeps: [2]
out: runs/dt-substeps
